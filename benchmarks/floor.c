/* The floor of benchmarks/master.py: a plain C loop over already-initialised FMU instances.
 *
 * The benchmark loads the FMUs' .so files with fmpy, instantiates and initialises them with
 * the system's parameters, then hands the fmi2Components and the FMI function pointers to
 * floor_run, which steps n_steps macro steps and returns. No result buffer, no checks beyond
 * the status, nothing else: this is what any master must at least spend.
 *
 * mode 0: fmi2DoStep only (the floor).
 * mode 1: per instance the master's calls: fmi2SetReal of its inputs (gathered from one
 *         array of values), fmi2DoStep, fmi2GetReal of its outputs into that array.
 * ns_step > 0: time kept as libcosim keeps it, in integer nanoseconds: t_k = k * ns_step,
 *         currentCommunicationPoint = t_k / 1e9 and h = t_k+1 / 1e9 - t_k / 1e9, so h jitters
 *         in its last bits as in libcosim. Otherwise t_k = start + k * h with h constant.
 *
 * Returns 0, or the 1-based step at which a call returned fmi2Discard or worse.
 */
#include <stddef.h>

typedef int (*set_real_fn)(void *, const unsigned int *, size_t, const double *);
typedef int (*do_step_fn)(void *, double, double, int);
typedef int (*get_real_fn)(void *, const unsigned int *, size_t, double *);

typedef struct {
    void *component;
    set_real_fn set_real;
    do_step_fn do_step;
    get_real_fn get_real;
    size_t n_in;
    const unsigned int *in_vr;
    const size_t *in_index; /* where in values each input is read */
    double *in_buf;
    size_t n_out;
    const unsigned int *out_vr;
    size_t out_index; /* where in values the outputs are written */
} floor_fmu;

/* The loop itself, out of line: a function that libffi calls (floor_run) is not seen as
 * entered by valgrind's callgrind, one that C calls is (benchmarks/instructions.py). */
__attribute__((noinline))
static long floor_steps(const floor_fmu *f, size_t n, double *values, double start, double h,
                        long n_steps, int mode, long long ns_step)
{
    for (long k = 0; k < n_steps; k++) {
        double t = start + (double)k * h, dt = h;
        if (ns_step > 0) {
            t = (double)((long long)k * ns_step) / 1e9;
            dt = (double)((long long)(k + 1) * ns_step) / 1e9 - t;
        }
        for (size_t i = 0; i < n; i++) {
            const floor_fmu *s = &f[i];
            if (mode == 1 && s->n_in) {
                for (size_t j = 0; j < s->n_in; j++)
                    s->in_buf[j] = values[s->in_index[j]];
                if (s->set_real(s->component, s->in_vr, s->n_in, s->in_buf) >= 2)
                    return k + 1;
            }
            if (s->do_step(s->component, t, dt, 1) >= 2)
                return k + 1;
            if (mode == 1 && s->n_out
                && s->get_real(s->component, s->out_vr, s->n_out, values + s->out_index) >= 2)
                return k + 1;
        }
    }
    return 0;
}

__attribute__((visibility("default")))
long floor_run(const floor_fmu *f, size_t n, double *values, double start, double h,
               long n_steps, int mode, long long ns_step)
{
    return floor_steps(f, n, values, start, h, n_steps, mode, ns_step);
}
