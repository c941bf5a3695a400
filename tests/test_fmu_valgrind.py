"""1000 instantiate / initialise / step / state / free cycles of every FMU under valgrind: no
leaks, no invalid accesses, no use of uninitialised memory (error paths included)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from fmpy import extract, read_model_description

from codegen.fmu import MODEL_NAMES
from codegen.fmu.build import DEFAULT_GENERATED, fmi_headers_dir
from modeling import build_model, load_params
from validation.cosim import FMI_CHOICES, ensure_fmus

GENERATED = DEFAULT_GENERATED
CYCLES = 1000

DRIVER = r"""
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#if FMI == 2
#include "fmi2Functions.h"
#else
#include "fmi3Functions.h"
#endif

#define LOAD(T, name) T *name = (T *)dlsym(lib, #name); if (!name) { puts(#name); return 2; }
#define CHECK(x) \
    do { if ((x) != 0) { printf("%s failed at cycle %d\n", #x, i); return 1; } } while (0)

#if FMI == 2
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...) { (void)e; (void)n; (void)s; (void)c; (void)m; }
#else
static void logger(fmi3InstanceEnvironment e, fmi3Status s, fmi3String c, fmi3String m)
{ (void)e; (void)s; (void)c; (void)m; }
#endif

int main(int argc, char **argv)
{
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    const char *token = argv[2];
    int cycles = atoi(argv[3]), i;
    double h = 0.002;
    if (!lib || argc < 4) { puts("dlopen failed"); return 2; }
    {
#if FMI == 2
    LOAD(fmi2InstantiateTYPE, fmi2Instantiate) LOAD(fmi2FreeInstanceTYPE, fmi2FreeInstance)
    LOAD(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
    LOAD(fmi2DoStepTYPE, fmi2DoStep) LOAD(fmi2TerminateTYPE, fmi2Terminate)
    LOAD(fmi2GetRealTYPE, fmi2GetReal) LOAD(fmi2SetRealTYPE, fmi2SetReal)
    LOAD(fmi2GetFMUstateTYPE, fmi2GetFMUstate) LOAD(fmi2FreeFMUstateTYPE, fmi2FreeFMUstate)
    LOAD(fmi2SerializedFMUstateSizeTYPE, fmi2SerializedFMUstateSize)
    LOAD(fmi2SerializeFMUstateTYPE, fmi2SerializeFMUstate)
    LOAD(fmi2DeSerializeFMUstateTYPE, fmi2DeSerializeFMUstate)
    LOAD(fmi2NewDiscreteStatesTYPE, fmi2NewDiscreteStates)
    LOAD(fmi2EnterContinuousTimeModeTYPE, fmi2EnterContinuousTimeMode)
    LOAD(fmi2GetDerivativesTYPE, fmi2GetDerivatives)
    LOAD(fmi2GetContinuousStatesTYPE, fmi2GetContinuousStates)
    LOAD(fmi2SetContinuousStatesTYPE, fmi2SetContinuousStates)
    LOAD(fmi2CompletedIntegratorStepTYPE, fmi2CompletedIntegratorStep)
    LOAD(fmi2ResetTYPE, fmi2Reset)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    for (i = 0; i < cycles; ++i) {
        int me = i % 4 == 3;
        fmi2Component c = fmi2Instantiate("v", me ? fmi2ModelExchange : fmi2CoSimulation,
                                          token, "", &cb, 0, 0);
        fmi2Component bad = fmi2Instantiate("v", fmi2CoSimulation, "{wrong}", "", &cb, 0, 0);
        fmi2FMUstate st = NULL, st2 = NULL;
        size_t size = 0;
        char *buf;
        fmi2ValueReference vr = 99999;
        double x[32], dx[32], v = 0.0 / 0.0;
        fmi2EventInfo ev;
        fmi2Boolean enter, term;
        if (!c || bad) { printf("instantiate at cycle %d\n", i); return 1; }
        CHECK(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0));
        CHECK(fmi2EnterInitializationMode(c));
        CHECK(fmi2ExitInitializationMode(c));
        if (fmi2GetReal(c, &vr, 1, x) != fmi2Error) return 1;
        vr = 7;
        if (fmi2SetReal(c, &vr, 1, &v) != fmi2Error) return 1;
        if (me) {
            CHECK(fmi2NewDiscreteStates(c, &ev));
            CHECK(fmi2EnterContinuousTimeMode(c));
            CHECK(fmi2GetContinuousStates(c, x, NX));
            CHECK(fmi2GetDerivatives(c, dx, NX));
            CHECK(fmi2SetContinuousStates(c, x, NX));
            CHECK(fmi2CompletedIntegratorStep(c, 1, &enter, &term));
        } else {
            CHECK(fmi2DoStep(c, 0.0, h, 1));
            if (fmi2DoStep(c, h, -h, 1) != fmi2Error) return 1;
        }
        CHECK(fmi2GetFMUstate(c, &st));
        CHECK(fmi2SerializedFMUstateSize(c, st, &size));
        buf = (char *)malloc(size);
        CHECK(fmi2SerializeFMUstate(c, st, buf, size));
        CHECK(fmi2DeSerializeFMUstate(c, buf, size, &st2));
        if (fmi2DeSerializeFMUstate(c, buf, size - 1, &st2) != fmi2Error) return 1;
        free(buf);
        CHECK(fmi2FreeFMUstate(c, &st));
        CHECK(fmi2FreeFMUstate(c, &st2));
        if (i % 10 == 0) CHECK(fmi2Reset(c));
        else CHECK(fmi2Terminate(c));
        fmi2FreeInstance(c);
    }
#else
    LOAD(fmi3InstantiateCoSimulationTYPE, fmi3InstantiateCoSimulation)
    LOAD(fmi3InstantiateModelExchangeTYPE, fmi3InstantiateModelExchange)
    LOAD(fmi3FreeInstanceTYPE, fmi3FreeInstance)
    LOAD(fmi3EnterInitializationModeTYPE, fmi3EnterInitializationMode)
    LOAD(fmi3ExitInitializationModeTYPE, fmi3ExitInitializationMode)
    LOAD(fmi3DoStepTYPE, fmi3DoStep) LOAD(fmi3TerminateTYPE, fmi3Terminate)
    LOAD(fmi3GetFloat64TYPE, fmi3GetFloat64) LOAD(fmi3SetFloat64TYPE, fmi3SetFloat64)
    LOAD(fmi3GetFMUStateTYPE, fmi3GetFMUState) LOAD(fmi3FreeFMUStateTYPE, fmi3FreeFMUState)
    LOAD(fmi3SerializedFMUStateSizeTYPE, fmi3SerializedFMUStateSize)
    LOAD(fmi3SerializeFMUStateTYPE, fmi3SerializeFMUState)
    LOAD(fmi3DeserializeFMUStateTYPE, fmi3DeserializeFMUState)
    LOAD(fmi3UpdateDiscreteStatesTYPE, fmi3UpdateDiscreteStates)
    LOAD(fmi3EnterContinuousTimeModeTYPE, fmi3EnterContinuousTimeMode)
    LOAD(fmi3GetContinuousStateDerivativesTYPE, fmi3GetContinuousStateDerivatives)
    LOAD(fmi3GetContinuousStatesTYPE, fmi3GetContinuousStates)
    LOAD(fmi3SetContinuousStatesTYPE, fmi3SetContinuousStates)
    LOAD(fmi3CompletedIntegratorStepTYPE, fmi3CompletedIntegratorStep)
    LOAD(fmi3ResetTYPE, fmi3Reset)
    for (i = 0; i < cycles; ++i) {
        int me = i % 4 == 3;
        fmi3Instance c = me ? fmi3InstantiateModelExchange("v", token, "", 0, 0, NULL, logger)
                            : fmi3InstantiateCoSimulation("v", token, "", 0, 0, 0, 0, NULL, 0,
                                                          NULL, logger, NULL);
        fmi3Instance bad = fmi3InstantiateCoSimulation("v", "{wrong}", "", 0, 0, 0, 0, NULL, 0,
                                                       NULL, logger, NULL);
        fmi3Instance bad2 = fmi3InstantiateCoSimulation("v", token, "", 0, 0, 1, 0, NULL, 0,
                                                        NULL, logger, NULL);
        fmi3FMUState st = NULL, st2 = NULL;
        size_t size = 0;
        fmi3Byte *buf;
        fmi3ValueReference vr = 99999;
        double x[32], dx[32], v = 0.0 / 0.0, last;
        fmi3Boolean b1, b2, b3, b4, b5;
        double next;
        if (!c || bad || bad2) { printf("instantiate at cycle %d\n", i); return 1; }
        CHECK(fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0));
        CHECK(fmi3ExitInitializationMode(c));
        if (fmi3GetFloat64(c, &vr, 1, x, 1) != fmi3Error) return 1;
        vr = 7;
        if (fmi3SetFloat64(c, &vr, 1, &v, 1) != fmi3Error) return 1;
        if (me) {
            CHECK(fmi3UpdateDiscreteStates(c, &b1, &b2, &b3, &b4, &b5, &next));
            CHECK(fmi3EnterContinuousTimeMode(c));
            CHECK(fmi3GetContinuousStates(c, x, NX));
            CHECK(fmi3GetContinuousStateDerivatives(c, dx, NX));
            CHECK(fmi3SetContinuousStates(c, x, NX));
            CHECK(fmi3CompletedIntegratorStep(c, 1, &b1, &b2));
        } else {
            CHECK(fmi3DoStep(c, 0.0, h, 1, &b1, &b2, &b3, &last));
            if (fmi3DoStep(c, h, 0.0, 1, &b1, &b2, &b3, &last) != fmi3Error) return 1;
        }
        CHECK(fmi3GetFMUState(c, &st));
        CHECK(fmi3SerializedFMUStateSize(c, st, &size));
        buf = (fmi3Byte *)malloc(size);
        CHECK(fmi3SerializeFMUState(c, st, buf, size));
        CHECK(fmi3DeserializeFMUState(c, buf, size, &st2));
        buf[size - 1] ^= 1;
        if (fmi3DeserializeFMUState(c, buf, size, &st2) != fmi3Error) return 1;
        free(buf);
        CHECK(fmi3FreeFMUState(c, &st));
        CHECK(fmi3FreeFMUState(c, &st2));
        if (i % 10 == 0) CHECK(fmi3Reset(c));
        else CHECK(fmi3Terminate(c));
        fmi3FreeInstance(c);
    }
#endif
    }
    dlclose(lib);
    puts("ok");
    return 0;
}
"""


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    model = build_model(load_params())
    return ensure_fmus(model, tmp_path_factory.getbasetemp() / "uvms-out" / "fmu", FMI_CHOICES,
                       generated=GENERATED)


@pytest.mark.slow
@pytest.mark.parametrize("version", FMI_CHOICES)
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_cycles_are_leak_free_under_valgrind(fmus, tmp_path, name, version):
    path = fmus[version][name]
    md = read_model_description(str(path))
    unzip = Path(extract(str(path), unzipdir=str(tmp_path / "x")))
    plat = "linux64" if version == "2.0" else "x86_64-linux"
    so = unzip / "binaries" / plat / f"{name}.so"
    src = tmp_path / "driver.c"
    src.write_text(DRIVER)
    exe = tmp_path / "driver"
    nx = md.numberOfContinuousStates
    subprocess.run(["cc", "-std=c99", "-O1", "-g", f"-DFMI={version[0]}", f"-DNX={nx}",
                    f"-I{fmi_headers_dir()}", str(src), "-o", str(exe), "-ldl"], check=True)
    cmd = ["valgrind", "--leak-check=full", "--show-leak-kinds=definite,indirect,possible",
           "--errors-for-leak-kinds=definite,indirect,possible", "--error-exitcode=3",
           "--track-origins=yes", str(exe), str(so), md.guid, str(CYCLES)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0 and "ok" in p.stdout, p.stdout + p.stderr[-4000:]
    assert "ERROR SUMMARY: 0 errors" in p.stderr
    assert "definitely lost" not in p.stderr or "definitely lost: 0 bytes" in p.stderr
