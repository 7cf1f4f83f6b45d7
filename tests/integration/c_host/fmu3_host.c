/*
 * fmu3_host: a minimal, generic FMI 3.0 co-simulation host in plain C (the FMI 3.0 sibling of fmu_host.c).
 *
 * It stands in for "another simulator" that imports FMI 3.0: it knows nothing about Python. It loads an
 * extracted FMU's shared library with dlopen(RTLD_NOW | RTLD_LOCAL), drives it through the FMI 3.0 C API
 * (fmi3InstantiateCoSimulation without event mode or early return, fmi3EnterInitializationMode with start and
 * stop time, fmi3ExitInitializationMode, an fmi3DoStep loop, fmi3GetFloat64, fmi3Terminate, fmi3FreeInstance),
 * dlcloses it and prints the requested Float64 outputs as CSV.
 *
 * Build (the headers come with fmpy, in <fmpy package>/c-code):
 *     gcc -std=c99 -O2 -Wall -I "$(python -c 'import fmpy, os; print(os.path.dirname(fmpy.__file__))')/c-code" \
 *         -o fmu3_host fmu3_host.c -ldl
 *
 * Usage: fmu3_host [options] FMU_DIR      (fmu3_host --help lists the options)
 *
 * Output: CSV on stdout, header "time,<vr>,<vr>,...", one row after initialization (time = start) and one after
 * every step, values printed with 17 significant digits (they parse back to the same double). FMU log messages
 * go to stderr. Inputs are piecewise constant in time as in fmu_host.c (value i from time i on, 0 before).
 *
 * Exit status: 0 success; 1 a load failure, an FMI call returned fmi3Discard, fmi3Error or fmi3Fatal, or
 * fmi3DoStep asked for event handling, an early return or the end of the simulation; 2 usage error;
 * 3 --state-check found a restored run that differs from the original one.
 */

#define _XOPEN_SOURCE 700 /* realpath, strdup, strtok_r */

#include <dirent.h>
#include <dlfcn.h>
#include <getopt.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

#ifndef RTLD_DEFAULT
#define RTLD_DEFAULT ((void *)0)
#endif

#define MAX_VARS 256
#define MAX_BREAKS 64
#define BINARY_DIR "binaries/x86_64-linux" /* FMI 3.0's platform tuple */

typedef struct {
    fmi3ValueReference vr;
    int n;
    double time[MAX_BREAKS];
    double value[MAX_BREAKS];
} Input;

typedef struct {
    const char *fmu_dir, *binary, *name, *token;
    double h, t0;
    long steps, state_check;
    int query;
    int nparam, ninput, noutput;
    fmi3ValueReference param_vr[MAX_VARS], output_vr[MAX_VARS];
    double param_value[MAX_VARS];
    Input input[MAX_VARS];
} Options;

typedef struct {
    void *lib;
    fmi3Instance c;
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *free_instance;
    fmi3EnterInitializationModeTYPE *enter_initialization;
    fmi3ExitInitializationModeTYPE *exit_initialization;
    fmi3TerminateTYPE *terminate;
    fmi3SetFloat64TYPE *set_float64;
    fmi3GetFloat64TYPE *get_float64;
    fmi3DoStepTYPE *do_step;
    fmi3GetFMUStateTYPE *get_state;
    fmi3SetFMUStateTYPE *set_state;
    fmi3FreeFMUStateTYPE *free_state;
    fmi3SerializedFMUStateSizeTYPE *serialized_size;
    fmi3SerializeFMUStateTYPE *serialize;
    fmi3DeserializeFMUStateTYPE *deserialize;
    fmi3GetVersionTYPE *get_version;
    fmi3Status worst; /* anything worse than fmi3Warning stops the run */
} Fmu;

static const char *status_name(fmi3Status s)
{
    static const char *names[] = {"fmi3OK", "fmi3Warning", "fmi3Discard", "fmi3Error", "fmi3Fatal"};
    return (s >= fmi3OK && s <= fmi3Fatal) ? names[s] : "unknown status";
}

/* FMI 3.0's logger: the message is plain text (no printf format, unlike FMI 2.0). */
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    fprintf(stderr, "[%s] %s %s: %s\n", env ? (const char *)env : "?", status_name(status), category ? category : "",
            message ? message : "");
}

static void usage(FILE *out)
{
    fputs("usage: fmu3_host [options] FMU_DIR\n"
          "Run an extracted FMI 3.0 co-simulation FMU and print Float64 outputs as CSV.\n"
          "  FMU_DIR                folder of the extracted FMU (" BINARY_DIR "/<id>.so, resources/)\n"
          "  --token TOKEN          the instantiationToken of its modelDescription.xml (required)\n"
          "  --step H               communication step size in s (required)\n"
          "  --steps N              number of steps (required)\n"
          "  --start T0             start time in s (default 0)\n"
          "  --name NAME            instance name (default \"instance\")\n"
          "  --binary PATH          the FMU's shared library (default: the only .so in FMU_DIR/" BINARY_DIR ")\n"
          "  --param VR=VALUE       set a Float64 parameter before initialization (repeatable)\n"
          "  --input VR=VALUE       constant Float64 input, set in initialization and before every step\n"
          "  --input VR=V1@T1,V2@T2,...\n"
          "                         piecewise-constant input: Vi from time Ti on, 0 before T1 (repeatable)\n"
          "  --output VR[,VR...]    Float64 value references to print (repeatable)\n"
          "  --query                print fmi3GetVersion and whether a libpython is in the process, without\n"
          "                         instantiating (--token, --step, --steps not needed)\n"
          "  --state-check K        after step K save the FMU state, finish, restore it (directly, then through\n"
          "                         serialization), rerun and require bit-identical outputs (exit 3 if not)\n",
          out);
}

static int fail_usage(const char *what, const char *arg)
{
    fprintf(stderr, *arg ? "fmu3_host: %s: '%s' (see --help)\n" : "fmu3_host: %s%s (see --help)\n", what, arg);
    return 2;
}

static int parse_double(const char *s, double *out)
{
    char *end;
    *out = strtod(s, &end);
    return end != s && *end == '\0';
}

static int parse_vr(const char *s, char **rest, fmi3ValueReference *vr)
{
    char *end;
    unsigned long v = strtoul(s, &end, 10);
    if (end == s || v > UINT_MAX)
        return 0;
    *vr = (fmi3ValueReference)v;
    *rest = end;
    return 1;
}

static int parse_setting(const char *arg, fmi3ValueReference *vr, double *value)
{
    char *rest;
    return parse_vr(arg, &rest, vr) && *rest == '=' && parse_double(rest + 1, value);
}

static int parse_input(const char *arg, Input *in)
{
    char *rest, *copy, *item, *save = NULL;
    int ok = 1;
    if (!parse_vr(arg, &rest, &in->vr) || *rest != '=')
        return 0;
    in->n = 0;
    if (!strchr(rest + 1, '@')) {
        in->n = 1;
        in->time[0] = -1e300;
        return parse_double(rest + 1, &in->value[0]);
    }
    copy = strdup(rest + 1);
    for (item = strtok_r(copy, ",", &save); item && ok; item = strtok_r(NULL, ",", &save)) {
        char *at = strchr(item, '@');
        if (!at || in->n == MAX_BREAKS) {
            ok = 0;
            break;
        }
        *at = '\0';
        ok = parse_double(item, &in->value[in->n]) && parse_double(at + 1, &in->time[in->n]) &&
             (in->n == 0 || in->time[in->n] > in->time[in->n - 1]);
        in->n++;
    }
    free(copy);
    return ok && in->n > 0;
}

static double input_value(const Input *in, double t)
{
    double v = 0.0;
    for (int i = 0; i < in->n && in->time[i] <= t; i++)
        v = in->value[i];
    return v;
}

static int parse_outputs(const char *arg, Options *o)
{
    const char *s = arg;
    char *rest;
    while (*s) {
        if (o->noutput == MAX_VARS || !parse_vr(s, &rest, &o->output_vr[o->noutput]))
            return 0;
        o->noutput++;
        if (*rest == ',')
            rest++;
        else if (*rest != '\0')
            return 0;
        s = rest;
    }
    return o->noutput > 0;
}

static int parse_number_option(int opt, Options *o)
{
    double d;
    if (opt == 'h')
        return parse_double(optarg, &o->h) && o->h > 0 ? 0 : fail_usage("--step needs a positive number", optarg);
    if (opt == 's')
        return parse_double(optarg, &o->t0) ? 0 : fail_usage("--start needs a number", optarg);
    if (!parse_double(optarg, &d) || d < 0 || d != (long)d)
        return fail_usage("expected a non-negative integer", optarg);
    *(opt == 'n' ? &o->steps : &o->state_check) = (long)d;
    return 0;
}

static int parse_args(int argc, char **argv, Options *o)
{
    static const struct option longopts[] = {
        {"token", required_argument, 0, 't'},  {"step", required_argument, 0, 'h'},
        {"steps", required_argument, 0, 'n'},  {"start", required_argument, 0, 's'},
        {"name", required_argument, 0, 'N'},   {"binary", required_argument, 0, 'b'},
        {"param", required_argument, 0, 'p'},  {"input", required_argument, 0, 'i'},
        {"output", required_argument, 0, 'o'}, {"state-check", required_argument, 0, 'k'},
        {"query", no_argument, 0, 'q'},        {"help", no_argument, 0, '?' + 1},
        {0, 0, 0, 0}};
    int opt, rc;
    memset(o, 0, sizeof *o);
    o->name = "instance";
    o->steps = -1;
    o->state_check = -1;
    while ((opt = getopt_long(argc, argv, "", longopts, NULL)) != -1) {
        switch (opt) {
        case 't': o->token = optarg; break;
        case 'N': o->name = optarg; break;
        case 'b': o->binary = optarg; break;
        case 'q': o->query = 1; break;
        case 'h':
        case 's':
        case 'n':
        case 'k':
            if ((rc = parse_number_option(opt, o)) != 0)
                return rc;
            break;
        case 'p':
            if (o->nparam == MAX_VARS || !parse_setting(optarg, &o->param_vr[o->nparam], &o->param_value[o->nparam]))
                return fail_usage("--param expects VR=VALUE", optarg);
            o->nparam++;
            break;
        case 'i':
            if (o->ninput == MAX_VARS || !parse_input(optarg, &o->input[o->ninput]))
                return fail_usage("--input expects VR=VALUE or VR=V1@T1,V2@T2,... with increasing times", optarg);
            o->ninput++;
            break;
        case 'o':
            if (!parse_outputs(optarg, o))
                return fail_usage("--output expects VR[,VR...]", optarg);
            break;
        case '?' + 1: usage(stdout); exit(0);
        default: usage(stderr); return 2;
        }
    }
    if (optind != argc - 1)
        return fail_usage("expected exactly one FMU_DIR", optind < argc ? argv[optind] : "");
    o->fmu_dir = argv[optind];
    if (o->query)
        return 0;
    if (!o->token || o->h <= 0 || o->steps < 0)
        return fail_usage("--token, --step and --steps are required", "");
    if (o->state_check > o->steps)
        return fail_usage("--state-check K needs K <= --steps", "");
    return 0;
}

/* The only *.so in FMU_DIR/binaries/x86_64-linux, malloc'ed (NULL if none or several). */
static char *find_binary(const char *fmu_dir)
{
    char dir[PATH_MAX], *found = NULL;
    struct dirent *e;
    DIR *d;
    int n = 0;
    snprintf(dir, sizeof dir, "%s/" BINARY_DIR, fmu_dir);
    if (!(d = opendir(dir)))
        return NULL;
    while ((e = readdir(d))) {
        size_t len = strlen(e->d_name);
        if (len > 3 && strcmp(e->d_name + len - 3, ".so") == 0 && n++ == 0) {
            found = malloc(strlen(dir) + len + 2);
            sprintf(found, "%s/%s", dir, e->d_name);
        }
    }
    closedir(d);
    if (n != 1) {
        free(found);
        return NULL;
    }
    return found;
}

static void *symbol(Fmu *f, const char *name, int *missing)
{
    void *s = dlsym(f->lib, name);
    if (!s) {
        fprintf(stderr, "fmu3_host: the FMU binary does not export %s\n", name);
        *missing = 1;
    }
    return s;
}

static int load_fmu(Fmu *f, const char *path)
{
    int missing = 0;
    memset(f, 0, sizeof *f);
    if (!(f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL))) {
        fprintf(stderr, "fmu3_host: cannot load %s: %s\n", path, dlerror());
        return 0;
    }
#define LOAD(field, type, name) f->field = (type *)symbol(f, name, &missing)
    LOAD(instantiate, fmi3InstantiateCoSimulationTYPE, "fmi3InstantiateCoSimulation");
    LOAD(free_instance, fmi3FreeInstanceTYPE, "fmi3FreeInstance");
    LOAD(enter_initialization, fmi3EnterInitializationModeTYPE, "fmi3EnterInitializationMode");
    LOAD(exit_initialization, fmi3ExitInitializationModeTYPE, "fmi3ExitInitializationMode");
    LOAD(terminate, fmi3TerminateTYPE, "fmi3Terminate");
    LOAD(set_float64, fmi3SetFloat64TYPE, "fmi3SetFloat64");
    LOAD(get_float64, fmi3GetFloat64TYPE, "fmi3GetFloat64");
    LOAD(do_step, fmi3DoStepTYPE, "fmi3DoStep");
    LOAD(get_state, fmi3GetFMUStateTYPE, "fmi3GetFMUState");
    LOAD(set_state, fmi3SetFMUStateTYPE, "fmi3SetFMUState");
    LOAD(free_state, fmi3FreeFMUStateTYPE, "fmi3FreeFMUState");
    LOAD(serialized_size, fmi3SerializedFMUStateSizeTYPE, "fmi3SerializedFMUStateSize");
    LOAD(serialize, fmi3SerializeFMUStateTYPE, "fmi3SerializeFMUState");
    LOAD(deserialize, fmi3DeserializeFMUStateTYPE, "fmi3DeserializeFMUState");
    LOAD(get_version, fmi3GetVersionTYPE, "fmi3GetVersion");
#undef LOAD
    return !missing;
}

static int ok(Fmu *f, fmi3Status s, const char *call, double t)
{
    if (s > f->worst)
        f->worst = s;
    if (s > fmi3Warning) {
        fprintf(stderr, "fmu3_host: %s returned %s at t = %.17g s\n", call, status_name(s), t);
        return 0;
    }
    return 1;
}

static int set_inputs(Fmu *f, const Options *o, double t)
{
    fmi3ValueReference vr[MAX_VARS];
    double v[MAX_VARS];
    if (o->ninput == 0)
        return 1;
    for (int i = 0; i < o->ninput; i++) {
        vr[i] = o->input[i].vr;
        v[i] = input_value(&o->input[i], t);
    }
    return ok(f, f->set_float64(f->c, vr, (size_t)o->ninput, v, (size_t)o->ninput), "fmi3SetFloat64 (inputs)", t);
}

static int get_outputs(Fmu *f, const Options *o, double *y, double t)
{
    size_t n = (size_t)o->noutput;
    return !n || ok(f, f->get_float64(f->c, o->output_vr, n, y, n), "fmi3GetFloat64", t);
}

static void print_row(double t, const double *y, int n)
{
    printf("%.17g", t);
    for (int i = 0; i < n; i++)
        printf(",%.17g", y[i]);
    putchar('\n');
}

/* One fmi3DoStep; its event outputs are initialised here (pythonfmu3 never writes them) and must stay false. */
static int step(Fmu *f, double t, double h)
{
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 last = t;
    if (!ok(f, f->do_step(f->c, t, h, fmi3True, &event, &terminate, &early, &last), "fmi3DoStep", t))
        return 0;
    if (event || terminate || early) {
        fprintf(stderr, "fmu3_host: fmi3DoStep at t = %.17g s set%s%s%s; this host supports none\n", t,
                event ? " eventHandlingNeeded" : "", terminate ? " terminateSimulation" : "",
                early ? " earlyReturn" : "");
        return 0;
    }
    return 1;
}

/* Steps k = from .. to-1 at t0 + k*h; outputs after each step go to rows (if not NULL) and stdout (if print). */
static int run_steps(Fmu *f, const Options *o, long from, long to, double *rows, int print)
{
    double y[MAX_VARS];
    for (long k = from; k < to; k++) {
        double t = o->t0 + (double)k * o->h, t_next = o->t0 + (double)(k + 1) * o->h;
        if (!set_inputs(f, o, t) || !step(f, t, t_next - t) || !get_outputs(f, o, y, t_next))
            return 0;
        if (rows)
            memcpy(rows + (size_t)(k - from) * (size_t)o->noutput, y, sizeof(double) * (size_t)o->noutput);
        if (print)
            print_row(t_next, y, o->noutput);
    }
    return 1;
}

static int same_rows(const double *a, const double *b, const Options *o, const char *how)
{
    size_t n = (size_t)(o->steps - o->state_check) * (size_t)o->noutput;
    for (size_t i = 0; i < n; i++) {
        if (memcmp(&a[i], &b[i], sizeof(double)) != 0) {
            long k = o->state_check + 1 + (long)(i / (size_t)o->noutput);
            fprintf(stderr, "fmu3_host: state check (%s): output vr %u differs at t = %.17g s: %.17g != %.17g\n",
                    how, o->output_vr[i % (size_t)o->noutput], o->t0 + (double)k * o->h, a[i], b[i]);
            return 0;
        }
    }
    fprintf(stderr, "fmu3_host: state check (%s): %ld steps after t = %.17g s identical\n", how,
            o->steps - o->state_check, o->t0 + (double)o->state_check * o->h);
    return 1;
}

/* 0 ok, 1 FMI failure, 3 mismatch. Called after step K with the original run printed up to K. */
static int state_check(Fmu *f, const Options *o)
{
    long k = o->state_check, n = o->steps - k;
    double t = o->t0 + (double)k * o->h;
    size_t size = 0, cells = (size_t)(n > 0 ? n : 1) * (size_t)(o->noutput ? o->noutput : 1);
    double *first = calloc(cells, sizeof(double)), *again = calloc(cells, sizeof(double));
    fmi3FMUState state = NULL;
    fmi3Byte *bytes = NULL;
    int rc = 1;

    if (!ok(f, f->get_state(f->c, &state), "fmi3GetFMUState", t) || !run_steps(f, o, k, o->steps, first, 1))
        goto done;
    if (!ok(f, f->set_state(f->c, state), "fmi3SetFMUState", t) || !run_steps(f, o, k, o->steps, again, 0))
        goto done;
    if (!same_rows(first, again, o, "get/set")) {
        rc = 3;
        goto done;
    }
    if (!ok(f, f->serialized_size(f->c, state, &size), "fmi3SerializedFMUStateSize", t))
        goto done;
    bytes = malloc(size ? size : 1);
    if (!ok(f, f->serialize(f->c, state, bytes, size), "fmi3SerializeFMUState", t) ||
        !ok(f, f->free_state(f->c, &state), "fmi3FreeFMUState", t))
        goto done;
    state = NULL;
    if (!ok(f, f->deserialize(f->c, bytes, size, &state), "fmi3DeserializeFMUState", t) ||
        !ok(f, f->set_state(f->c, state), "fmi3SetFMUState (deserialized)", t) ||
        !run_steps(f, o, k, o->steps, again, 0))
        goto done;
    rc = same_rows(first, again, o, "serialized, freed, deserialized") ? 0 : 3;
    fprintf(stderr, "fmu3_host: serialized FMU state: %zu bytes\n", size);
done:
    if (state)
        f->free_state(f->c, &state);
    free(bytes);
    free(first);
    free(again);
    return rc;
}

/* Instantiate and initialize; print the header and the row at t0. 0 on success, else the exit status. */
static int start(Fmu *f, const Options *o, const char *resources)
{
    double y[MAX_VARS], t_stop = o->t0 + (double)o->steps * o->h;
    f->c = f->instantiate(o->name, o->token, resources, fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0,
                          (fmi3InstanceEnvironment)o->name, logger, NULL);
    if (!f->c) {
        fprintf(stderr, "fmu3_host: fmi3InstantiateCoSimulation failed (resource path %s)\n", resources);
        f->worst = fmi3Fatal;
        return 1;
    }
    if (o->nparam && !ok(f, f->set_float64(f->c, o->param_vr, (size_t)o->nparam, o->param_value, (size_t)o->nparam),
                         "fmi3SetFloat64 (params)", o->t0))
        return 1;
    if (!ok(f, f->enter_initialization(f->c, fmi3False, 0.0, o->t0, fmi3True, t_stop), "fmi3EnterInitializationMode",
            o->t0) ||
        !set_inputs(f, o, o->t0) || !ok(f, f->exit_initialization(f->c), "fmi3ExitInitializationMode", o->t0) ||
        !get_outputs(f, o, y, o->t0))
        return 1;
    printf("time");
    for (int i = 0; i < o->noutput; i++)
        printf(",%u", o->output_vr[i]);
    putchar('\n');
    print_row(o->t0, y, o->noutput);
    return 0;
}

static int simulate(Fmu *f, const Options *o, const char *resources)
{
    int rc = start(f, o, resources);
    if (rc)
        return rc;
    if (o->state_check >= 0) {
        if (!run_steps(f, o, 0, o->state_check, NULL, 1))
            return 1;
        if ((rc = state_check(f, o)) != 0)
            return rc;
    } else if (!run_steps(f, o, 0, o->steps, NULL, 1)) {
        return 1;
    }
    return ok(f, f->terminate(f->c), "fmi3Terminate", o->t0 + (double)o->steps * o->h) ? 0 : 1;
}

int main(int argc, char **argv)
{
    Options o;
    Fmu f;
    char resources[PATH_MAX + 16], abs[PATH_MAX], *binary;
    int rc = parse_args(argc, argv, &o);
    if (rc)
        return rc;
    setvbuf(stdout, NULL, _IOLBF, 0);
    binary = o.binary ? strdup(o.binary) : find_binary(o.fmu_dir);
    if (!binary) {
        fprintf(stderr, "fmu3_host: no single .so in %s/" BINARY_DIR "; pass --binary\n", o.fmu_dir);
        return 1;
    }
    snprintf(resources, sizeof resources, "%s/resources", o.fmu_dir);
    if (!realpath(resources, abs)) {
        fprintf(stderr, "fmu3_host: resources folder %s not found\n", resources);
        free(binary);
        return 1;
    }
    snprintf(resources, sizeof resources, "%s/", abs); /* FMI 3.0: an absolute path, trailing separator */
    if (!load_fmu(&f, binary)) {
        free(binary);
        return 1;
    }
    if (o.query) {
        printf("fmi3GetVersion=%s\n", f.get_version());
        printf("libpython in process=%s\n", dlsym(RTLD_DEFAULT, "Py_IsInitialized") ? "yes" : "no");
    } else {
        rc = simulate(&f, &o, resources);
    }
    if (f.c && f.worst != fmi3Fatal)
        f.free_instance(f.c);
    if (dlclose(f.lib) != 0) {
        fprintf(stderr, "fmu3_host: dlclose failed: %s\n", dlerror());
        rc = rc ? rc : 1;
    }
    free(binary);
    fflush(stdout);
    return rc;
}
