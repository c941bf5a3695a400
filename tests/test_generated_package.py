"""generated_c/ used from its headers alone, as another project would (issue 13): the CMake
package (find_package and add_subdirectory), the pkg-config files, the start and nominal
configurations, the ignored-input marks, and a freestanding Cortex-M4F link."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from codegen import GENERATOR_VERSION
from codegen.generate import REPO_ROOT
from codegen.kernels import KERNELS
from modeling.assembly import start_configuration
from modeling.controller import MODE_COOPERATIVE, build_controller_functions
from modeling.model import build_model, nominal_friction
from modeling.params import load_params

GEN = REPO_ROOT / "generated_c"
WARN = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]


def _tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:  # the README test command installs it (scripts/setup.sh --test)
        pytest.fail(f"{name} not found: run scripts/setup.sh --test")
    return path


def _run(cmd: list[str], **kw: object) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert res.returncode == 0, f"{' '.join(map(str, cmd))}\n{res.stdout}\n{res.stderr}"
    return res


# The consumer: closure at the start and nominal configurations in both precisions, the double
# controller at the nominal configuration with its defaults, and the same call with every
# entry the header marks as ignored set to garbage (the result must not move by one bit).
CONSUMER = r"""
#include <stdio.h>
#include <string.h>
#include "uvms.h"
#include "uvmsf.h"
#include "uvms_bus.h"

static double max_abs_d(const double *x, int n) {
    double m = 0.0; int i;
    for (i = 0; i < n; ++i) { double a = x[i] < 0.0 ? -x[i] : x[i]; if (a > m) m = a; }
    return m;
}
static float max_abs_f(const float *x, int n) {
    float m = 0.0f; int i;
    for (i = 0; i < n; ++i) { float a = x[i] < 0.0f ? -x[i] : x[i]; if (a > m) m = a; }
    return m;
}

int main(void) {
    static const double start[UVMS_N_ALL] = UVMS_START_Q_ALL;
    static const double nominal[UVMS_N_ALL] = UVMS_NOMINAL_Q_ALL;
    static const float start_f[UVMS_N_ALL] = UVMSF_START_Q_ALL;
    static const double q_u_dot[UVMS_N_U] = UVMS_NOMINAL_Q_U_DOT;
    static const double kp[3] = UVMS_DEFAULT_KP, kd[3] = UVMS_DEFAULT_KD;
    static const double weights[UVMS_N_R] = UVMS_DEFAULT_WEIGHTS;
    static const double f_d[6] = UVMS_DEFAULT_DISTURBANCE;
    uvms_closure_in ci; uvms_closure_out co; uvms_closure_work cw;
    uvmsf_closure_in fi; uvmsf_closure_out fo; uvmsf_closure_work fw;
    uvms_cooperative_controller_in in; uvms_cooperative_controller_out a, b;
    uvms_cooperative_controller_work w;
    int i, status = 0;

    memcpy(ci.q_all, start, sizeof start);
    status |= uvms_closure(&ci, &co, &cw);
    printf("closure_start %.17g\n", max_abs_d(co.closure, UVMS_N_CLOSURE));
    memcpy(ci.q_all, nominal, sizeof nominal);
    status |= uvms_closure(&ci, &co, &cw);
    printf("closure_nominal %.17g\n", max_abs_d(co.closure, UVMS_N_CLOSURE));
    memcpy(fi.q_all, start_f, sizeof start_f);
    status |= uvmsf_closure(&fi, &fo, &fw);
    printf("closure_start_float %.9g\n", (double)max_abs_f(fo.closure, UVMS_N_CLOSURE));

    memcpy(in.q_all, nominal, sizeof nominal);
    memcpy(in.q_all_d, nominal, sizeof nominal);
    for (i = 0; i < UVMS_N_U; ++i) {
        in.q_u_dot[i] = q_u_dot[i];
        in.q_u_dot_d[i] = q_u_dot[i];
        in.q_all_d[UVMS_IDX_W1 + i] += 0.01;  /* a tracking error, so that u != 0 */
    }
    memcpy(in.f_d, f_d, sizeof f_d);
    memcpy(in.kp, kp, sizeof kp);
    memcpy(in.kd, kd, sizeof kd);
    memcpy(in.weights, weights, sizeof weights);
    in.mode = UVMS_MODE_COOPERATIVE;
    status |= uvms_cooperative_controller(&in, &a, &w);
    for (i = 0; i < UVMS_N_ALL; ++i)
        if (i < UVMS_IDX_W1 || i > UVMS_IDX_W3) in.q_all_d[i] = 1e3 + i;  /* ignored */
    for (i = 0; i < 3; ++i) in.q_all[i] = -5e2 - i;                     /* ignored: x y z */
    status |= uvms_cooperative_controller(&in, &b, &w);
    printf("ignored_changes_nothing %d\n", memcmp(&a, &b, sizeof a) == 0);
    printf("tau_r");
    for (i = 0; i < UVMS_N_R; ++i) printf(" %.17g", a.tau_r[i]);
    printf("\nsha %s\nprotocol_messages %d\nstatus %d\n", UVMS_PARAMS_SHA256,
           UVMS_BUS_FRAME_ID_COUNT_CHECK, status);
    return status != 0;
}
"""


def _consumer_source(tmp: Path) -> Path:
    bus = (GEN / "protocol" / "uvms_bus.h").read_text()
    # any frame-id macro of the cantools header proves the protocol library's headers are found
    frame = re.search(r"#define (UVMS_BUS_\w+_FRAME_ID) ", bus)
    assert frame, "no frame id in generated_c/protocol/uvms_bus.h"
    src = tmp / "main.c"
    src.write_text(CONSUMER.replace("UVMS_BUS_FRAME_ID_COUNT_CHECK", f"(int){frame.group(1)}"))
    return src


def _parse(stdout: str) -> dict[str, str]:
    return dict(line.split(" ", 1) for line in stdout.strip().splitlines())


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """generated_c/ configured, built and installed with CMake into a fresh prefix."""
    cmake = _tool("cmake")
    _tool("ninja")
    tmp = tmp_path_factory.mktemp("uvms_pkg")
    build, prefix = tmp / "build", tmp / "prefix"
    _run([cmake, "-S", str(GEN), "-B", str(build), "-G", "Ninja",
          f"-DCMAKE_INSTALL_PREFIX={prefix}", "-DCMAKE_BUILD_TYPE=Release",
          "-DCMAKE_C_FLAGS=" + " ".join(WARN[1:])])
    _run([cmake, "--build", str(build)])
    _run([cmake, "--install", str(build)])
    return prefix


@pytest.fixture(scope="module")
def expected() -> dict[str, object]:
    """What the consumer must print, from the CasADi model (not from the generated C)."""
    model = build_model(load_params())
    p = model.params
    conf = json.loads((GEN / "manifest.json").read_text())
    q = np.array(_constant("NOMINAL_Q_ALL"))
    q_d = q.copy()
    lay = model.layout
    q_d[lay.independent] += 0.01
    qd = np.array(_constant("NOMINAL_Q_U_DOT"))
    ctrl = build_controller_functions(model)["cooperative_controller"]
    tau, _ = ctrl(q, qd, q_d, qd, np.array(p.disturbance.wrench), np.array(p.controller.kp),
                  np.array(p.controller.kd), np.array(p.weights), MODE_COOPERATIVE)
    return {"tau_r": np.asarray(tau, float).ravel(), "sha": conf["params_sha256"], "model": model,
            "friction": nominal_friction(p)}


def _constant(name: str) -> list[float]:
    text = (GEN / "double" / "uvms_params.h").read_text()
    m = re.search(rf"#define UVMS_{name} \{{ ([^}}]*) \}}", text)
    assert m, f"UVMS_{name} missing from uvms_params.h"
    return [float(x) for x in m.group(1).split(",")]


def _check_consumer_output(stdout: str, expected: dict[str, object]) -> None:
    out = _parse(stdout)
    assert out["status"] == "0"
    assert float(out["closure_start"]) < 1e-11
    assert float(out["closure_nominal"]) < 1e-9
    assert float(out["closure_start_float"]) < 1e-5
    assert out["ignored_changes_nothing"] == "1"
    tau = np.array([float(x) for x in out["tau_r"].split()])
    np.testing.assert_allclose(tau, expected["tau_r"], rtol=1e-10, atol=1e-10)
    assert out["sha"] == expected["sha"]


def test_find_package_consumer(installed: Path, expected: dict[str, object],
                               tmp_path: Path) -> None:
    """A project with find_package(uvms <version> EXACT REQUIRED) links uvms::double,
    uvms::float and uvms::protocol from the install and gets the parameter hash."""
    cmake = _tool("cmake")
    src = _consumer_source(tmp_path)
    (tmp_path / "CMakeLists.txt").write_text(f"""
cmake_minimum_required(VERSION 3.18)
project(consumer C)
find_package(uvms {GENERATOR_VERSION} EXACT REQUIRED)
add_executable(consumer {src.name})
set_target_properties(consumer PROPERTIES C_STANDARD 99 C_EXTENSIONS OFF)
target_compile_options(consumer PRIVATE -Wall -Wextra -Wpedantic -Werror)
target_link_libraries(consumer PRIVATE uvms::double uvms::float uvms::protocol)
file(WRITE "${{CMAKE_BINARY_DIR}}/hash.txt" "${{UVMS_PARAMS_SHA256}}")
""")
    build = tmp_path / "build"
    _run([cmake, "-S", str(tmp_path), "-B", str(build), "-G", "Ninja",
          f"-DCMAKE_PREFIX_PATH={installed}"])
    _run([cmake, "--build", str(build)])
    assert (build / "hash.txt").read_text() == expected["sha"]
    _check_consumer_output(_run([str(build / "consumer")]).stdout, expected)


def test_pkg_config_consumer(installed: Path, expected: dict[str, object],
                             tmp_path: Path) -> None:
    """gcc main.c $(pkg-config --cflags --libs uvms-double uvms-float uvms-protocol)."""
    pkg = _tool("pkg-config")
    env = {**os.environ, "PKG_CONFIG_PATH": str(installed / "lib" / "pkgconfig")}
    flags = _run([pkg, "--cflags", "--libs", "uvms-double", "uvms-float", "uvms-protocol"],
                 env=env).stdout.split()
    version = _run([pkg, "--modversion", "uvms-float"], env=env).stdout.strip()
    assert version == GENERATOR_VERSION
    src = _consumer_source(tmp_path)
    exe = tmp_path / "consumer"
    _run(["gcc", *WARN, str(src), "-o", str(exe), *flags])
    _check_consumer_output(_run([str(exe)]).stdout, expected)


def test_add_subdirectory_consumer(expected: dict[str, object], tmp_path: Path) -> None:
    """add_subdirectory(generated_c) compiles the files in place (no install, no copy)."""
    cmake = _tool("cmake")
    src = _consumer_source(tmp_path)
    (tmp_path / "CMakeLists.txt").write_text(f"""
cmake_minimum_required(VERSION 3.18)
project(consumer C)
add_subdirectory("{GEN.as_posix()}" uvms)
add_executable(consumer {src.name})
target_compile_options(consumer PRIVATE -std=c99 -Wall -Wextra -Wpedantic -Werror)
target_link_libraries(consumer PRIVATE uvms::double uvms::float uvms::protocol)
file(WRITE "${{CMAKE_BINARY_DIR}}/hash.txt" "${{UVMS_PARAMS_SHA256}}")
""")
    build = tmp_path / "build"
    _run([cmake, "-S", str(tmp_path), "-B", str(build), "-G", "Ninja"])
    log = _run([cmake, "--build", str(build), "--verbose"]).stdout
    assert str(GEN / "float" / "uvmsf_closure.c") in log  # compiled in place
    assert (build / "hash.txt").read_text() == expected["sha"]
    _check_consumer_output(_run([str(build / "consumer")]).stdout, expected)


def test_cmake_lists_every_source_of_the_tree() -> None:
    """The generated CMakeLists.txt names exactly the .c files of double/, float/, protocol/."""
    text = (GEN / "CMakeLists.txt").read_text()
    listed = set(re.findall(r"^\s+((?:double|float|protocol)/\S+\.c)$", text, re.M))
    present = {p.relative_to(GEN).as_posix() for d in ("double", "float", "protocol")
               for p in (GEN / d).glob("*.c")}
    assert listed == present


def test_configurations_close_the_loop(expected: dict[str, object]) -> None:
    """UVMS_START_Q_ALL is the model's start configuration; the nominal one closes the loop
    and lies on the task (valve at start + turn / 2); both checked with the CasADi closure."""
    model = expected["model"]
    start = np.array(_constant("START_Q_ALL"))
    nominal = np.array(_constant("NOMINAL_Q_ALL"))
    np.testing.assert_allclose(start, start_configuration(model), atol=1e-11)
    assert np.max(np.abs(model.eval("closure", start))) < 1e-11
    assert np.max(np.abs(model.eval("closure", nominal))) < 1e-9
    i_v = model.layout.i_v
    assert nominal[i_v] == pytest.approx(start[i_v] + model.params.task.valve_turn / 2, abs=1e-9)


def test_ignored_inputs_match_casadi_dependencies() -> None:
    """Every entry marked ignored in the manifest (and so in the header) is one that no output
    of the model's own Function depends on (CasADi's structural dependency analysis), and the
    header says so; the controller's q_all_d marks are exactly the non-W entries."""
    from codegen.generate import build_kernels

    manifest = json.loads((GEN / "manifest.json").read_text())
    model = build_model(load_params())
    marked = {n: i["ignored_inputs"] for n, i in manifest["functions"].items()
              if i["ignored_inputs"]}
    kernels, _ = build_kernels(model, [s for s in KERNELS if s.name in marked])
    assert {k.name for k in kernels} == set(marked)
    for k in kernels:
        f = k.function
        outs = [f.name_out(i) for i in range(f.n_out())]
        header = (GEN / "double" / f"uvms_{k.name}.h").read_text()
        for field, nz in marked[k.name].items():
            # which_depends: for each non-zero of the input, does any output depend on it
            dep = np.asarray(f.which_depends(field, outs, 1, False), dtype=bool).reshape(-1)
            assert not dep[nz].any(), (k.name, field)
            assert dep.size == len(nz) or dep.any(), (k.name, field)  # the rest is read
            assert f" *   in->{field}" in header, (k.name, field)
    ctrl = marked["cooperative_controller"]
    lay = model.layout
    assert sorted(ctrl["q_all_d"]) == [i for i in range(lay.n_all) if i not in lay.independent]


def test_float_kernels_link_freestanding(tmp_path: Path) -> None:
    """Every float kernel links for the Cortex-M4F with -nostdlib: only libm (newlib's, which
    itself needs __errno), libgcc and the memset/memcpy that C compilers may emit, here given
    by the test; any other libc dependency fails the link."""
    gcc = _tool("arm-none-eabi-gcc")
    flags = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-O2",
             "-ffreestanding", *WARN, "-Wdouble-promotion"]
    entry = tmp_path / "entry.c"
    entry.write_text(r"""
#include <stddef.h>
#include "uvmsf.h"
void *memset(void *d, int c, size_t n);
void *memcpy(void *d, const void *s, size_t n);
int *__errno(void);
void *memset(void *d, int c, size_t n) {
    unsigned char *p = d; while (n--) *p++ = (unsigned char)c; return d; }
void *memcpy(void *d, const void *s, size_t n) {
    unsigned char *p = d; const unsigned char *q = s; while (n--) *p++ = *q++; return d; }
static int errno_value;
int *__errno(void) { return &errno_value; }
void Reset_Handler(void);
void Reset_Handler(void) {
    static uvmsf_cooperative_controller_in in;
    static uvmsf_cooperative_controller_out out;
    static uvmsf_cooperative_controller_work w;
    (void)uvmsf_cooperative_controller(&in, &out, &w);
    for (;;) {}
}
""")
    sources = sorted((GEN / "float").glob("*.c"))
    elf = tmp_path / "kernels.elf"
    _run([gcc, *flags, f"-I{GEN / 'float'}", f"-I{GEN}", str(entry), *map(str, sources),
          "-nostdlib", "-nostartfiles", "-Wl,--entry=Reset_Handler", "-Wl,--no-gc-sections",
          "-lm", "-lgcc", "-o", str(elf)])
    nm = _run([_tool("arm-none-eabi-nm"), str(elf)]).stdout
    defined = {line.split()[-1] for line in nm.splitlines() if len(line.split()) == 3}
    assert {"uvmsf_trajectory_step", "sinf", "memset"} <= defined
