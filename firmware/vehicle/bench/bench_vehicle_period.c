/* Benchmark of the vehicle firmware's control period (not a ctest): instructions per period
 * under QEMU (-icount shift=0: platform_counter() ticks x platform_instructions_per_tick()), ns
 * on the host. Representative periods: ARM, START, then the first BENCH_PERIODS periods of the
 * valve task (speed ramp and cruise) in cooperative mode with perfect tracking (each period the
 * joints and navigation report the configuration commanded in the period before, so every
 * period runs the full assembly, trajectory step and controller). A period is what the loop
 * does between the board's receive and send calls: the bus adapter takes the period's frames
 * (six JointFeedback, four Nav, made beforehand by the protocol layer as the peers would send
 * them), the core runs, the adapter makes the outgoing frames. Prints, for
 * `uvms firmware report` (firmware/tools/report.py):
 *
 *     fw_bench vehicle control_period_instructions_max N     adapter + core
 *     fw_bench vehicle control_period_instructions_median N
 *     fw_bench vehicle core_period_instructions_max N        vehicle_app_period() alone
 *     fw_bench vehicle core_period_instructions_median N
 *     fw_bench vehicle arm_period_instructions N             the ARM period (kernel dry run)
 *     fw_bench vehicle observer_period_instructions_max N    adapter + core, disturbance
 *     fw_bench vehicle observer_period_instructions_median N   source OBSERVER (the observer
 *     fw_bench vehicle observer_core_instructions_max N        kernel runs every period)
 *     fw_bench vehicle observer_core_instructions_median N
 *     fw_bench vehicle stack_peak_bytes N
 *
 * (host: ..._ns instead of ..._instructions, no stack figure). */
#include <string.h>

#include "fw/fw_format.h"
#include "fw/platform.h"
#include "vehicle/vehicle_app.h"
#include "vehicle/vehicle_bus.h"
#include "vehicle_test_support.h"

#define BENCH_PERIODS 2000
#define N_RX 10

static vehicle_app g_app;
static vehicle_bus g_bus;
static uvms_bus_tx g_peer_tx;
static uint32_t g_cost[BENCH_PERIODS], g_core[BENCH_PERIODS];

typedef struct rx_frame {
    fw_bus bus;
    fw_can_frame frame;
} rx_frame;

/* The frames the peers send in a period in which the system is at @p q. */
static void peer_frames(const float q[UVMS_N_ALL], rx_frame rx[N_RX])
{
    uvms_bus_msg m;
    int i, k;
    for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
        memset(&m, 0, sizeof m);
        m.kind = UVMS_MSG_JOINT_FEEDBACK;
        m.node = (uint8_t)(i % 3 + 1);
        m.u.feedback.angle_rad = vehicle_wrap_angle(q[UVMS_IDX_W1 + i]);
        m.u.feedback.enabled = true;
        rx[i].bus = i < 3 ? FW_BUS_WORKING_ARM : FW_BUS_CLAMPING_ARM;
        (void)uvms_bus_encode(&g_peer_tx, rx[i].bus, &m, &rx[i].frame);
    }
    for (k = 0; k < 4; ++k) {
        memset(&m, 0, sizeof m);
        m.kind = (uvms_msg_kind)(UVMS_MSG_NAV_POSITION + k);
        for (i = 0; i < 3 && k < 2; ++i) {
            m.u.vec3.v[i] = q[3 * k + i];
        }
        rx[6 + k].bus = FW_BUS_HOST;
        (void)uvms_bus_encode(&g_peer_tx, FW_BUS_HOST, &m, &rx[6 + k].frame);
    }
}

static uint32_t cost_since(uint64_t t0)
{
    uint64_t ticks = platform_counter() - t0;
    uint32_t ipt = platform_instructions_per_tick();
    return (uint32_t)(ipt != 0u ? ticks * ipt : ticks);
}

static void sort(uint32_t *v, int n)
{
    int i, j;
    for (i = 1; i < n; ++i) {
        uint32_t x = v[i];
        for (j = i; j > 0 && v[j - 1] > x; --j) {
            v[j] = v[j - 1];
        }
        v[j] = x;
    }
}

/* "fw_bench vehicle <name>_instructions<suffix> v" (host: _ns). */
static void metric(const char *name, const char *suffix, uint32_t v)
{
    fw_print("fw_bench vehicle ");
    fw_print(name);
    fw_print(platform_instructions_per_tick() != 0u ? "_instructions" : "_ns");
    fw_print(suffix);
    fw_print(" ");
    fw_print_uint(v);
    fw_print("\n");
}

/* ARM, START and BENCH_PERIODS periods of the task with disturbance source @p source; the
 * sorted costs in g_cost (whole period) and g_core (vehicle_app_period), the ARM period's in
 * *arm_cost. Returns the number of periods not RUNNING (0 expected). */
static int run_task(uint8_t source, uint32_t *arm_cost)
{
    static vehicle_inputs in;
    static vehicle_outputs out;
    static rx_frame rx[N_RX];
    static vehicle_bus_frame tx[VEHICLE_BUS_MAX_TX];
    float q0[UVMS_N_ALL];
    uint64_t t0, t1;
    int k, i, faults = 0;
    memset(&in, 0, sizeof in);
    (void)vts_closed_configuration(q0);
    (void)vehicle_app_init(&g_app, NULL);
    vehicle_bus_init(&g_bus);
    uvms_bus_tx_init(&g_peer_tx);
    vts_healthy_inputs(q0, &in);
    in.op.source_received = true;
    in.op.disturbance_source = source;
    vts_run(&g_app, &in, 3, &out);
    in.op.source_received = false;
    in.op.command = VEHICLE_CMD_ARM;
    t0 = platform_counter();
    vehicle_app_period(&g_app, &in, &out);
    *arm_cost = cost_since(t0);
    in.op.command = VEHICLE_CMD_START;
    vehicle_app_period(&g_app, &in, &out);
    for (k = 0; k < BENCH_PERIODS; ++k) {
        peer_frames(g_app.q_all_d, rx);
        t0 = platform_counter();
        vehicle_bus_begin(&g_bus, &in);
        for (i = 0; i < N_RX; ++i) {
            (void)vehicle_bus_receive(&g_bus, rx[i].bus, &rx[i].frame, &in);
        }
        vehicle_bus_finish(&g_bus, &in);
        /* The benchmark's modules have the vehicle's hash (the query exchange is not run). */
        for (i = 0; i < VEHICLE_N_JOINTS; ++i) {
            in.joints[i].hash_ok = true;
        }
        t1 = platform_counter();
        vehicle_app_period(&g_app, &in, &out);
        g_core[k] = cost_since(t1);
        (void)vehicle_bus_transmit(&g_bus, &out, tx);
        g_cost[k] = cost_since(t0);
        faults += out.state != VEHICLE_STATE_RUNNING || out.disturbance_source != source;
    }
    if (faults != 0) {
        fw_print("bench_vehicle_period: the task did not run (state ");
        fw_print(vehicle_state_name(out.state));
        fw_print(")\n");
    }
    sort(g_cost, BENCH_PERIODS);
    sort(g_core, BENCH_PERIODS);
    return faults;
}

int main(void)
{
    uint32_t arm_cost, arm_observer;
    platform_init();
    if (run_task((uint8_t)VEHICLE_DISTURBANCE_ZERO, &arm_cost) != 0) {
        return 1;
    }
    metric("control_period", "_max", g_cost[BENCH_PERIODS - 1]);
    metric("control_period", "_median", g_cost[BENCH_PERIODS / 2]);
    metric("core_period", "_max", g_core[BENCH_PERIODS - 1]);
    metric("core_period", "_median", g_core[BENCH_PERIODS / 2]);
    metric("arm_period", "", arm_cost);
    if (run_task((uint8_t)VEHICLE_DISTURBANCE_OBSERVER, &arm_observer) != 0) {
        return 1;
    }
    metric("observer_period", "_max", g_cost[BENCH_PERIODS - 1]);
    metric("observer_period", "_median", g_cost[BENCH_PERIODS / 2]);
    metric("observer_core", "_max", g_core[BENCH_PERIODS - 1]);
    metric("observer_core", "_median", g_core[BENCH_PERIODS / 2]);
    if (platform_instructions_per_tick() != 0u) {
        fw_print("fw_bench vehicle stack_peak_bytes ");
        fw_print_uint(platform_stack_peak());
        fw_print("\n");
    }
    return 0;
}
