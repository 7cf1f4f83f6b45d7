/*
 * fmu_host: a minimal, generic FMI 2.0 co-simulation host in plain C.
 *
 * It stands in for "another simulator" (a C/C++ importer, a SIL rig, a Simulink S-function): it knows nothing
 * about Python. It loads an extracted FMU's shared library with dlopen, drives it through the FMI 2.0 C API
 * (fmi2Instantiate with a file:/// resource URI, fmi2SetupExperiment, initialization, an fmi2DoStep loop,
 * fmi2GetReal, fmi2Terminate, fmi2FreeInstance), dlcloses it and prints the requested outputs as CSV.
 *
 * Build (the headers come with fmpy, in <fmpy package>/c-code):
 *     gcc -std=c99 -O2 -Wall -I "$(python -c 'import fmpy, os; print(os.path.dirname(fmpy.__file__))')/c-code" \
 *         -o fmu_host fmu_host.c -ldl
 *
 * Usage: fmu_host [options] FMU_DIR      (fmu_host --help lists the options)
 *        fmu_host [options] FMU_DIR --next [options] FMU_DIR ...
 *                                       several FMUs in one process, each with its --csv, stepped in lockstep
 *
 * It loads the FMU's binary with dlopen(RTLD_NOW | RTLD_LOCAL), as the FMI standard's compliance checker does: a
 * library the FMU loads as a dependency is not in the global scope.
 *
 * Output: CSV on stdout (or --csv FILE), header "time,<vr>,<vr>,...", one row after initialization (time =
 * start) and one after every step, values printed with 17 significant digits (they parse back to the same
 * double). FMU log messages go to stderr.
 *
 * Exit status: 0 success; 1 a load failure or an FMI call returned fmi2Discard, fmi2Error or fmi2Fatal; 2 usage
 * error; 3 --state-check found a restored run that differs from the original one.
 */

#define _XOPEN_SOURCE 700 /* realpath, strdup, strtok_r */

#include <dirent.h>
#include <dlfcn.h>
#include <getopt.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

#ifndef RTLD_DEFAULT /* glibc defines it for _GNU_SOURCE only before POSIX.1-2024 */
#define RTLD_DEFAULT ((void *)0)
#endif

#define MAX_VARS 256
#define MAX_BREAKS 64

/* A Real input: piecewise constant in time, value[i] from time[i] on (0 before time[0]). */
typedef struct {
    fmi2ValueReference vr;
    int n;
    double time[MAX_BREAKS];
    double value[MAX_BREAKS];
} Input;

typedef struct {
    const char *fmu_dir, *binary, *resources, *name, *guid, *libpython, *csv;
    double h, t0;
    long steps, state_check;
    int query;
    int nparam, ninput, noutput;
    fmi2ValueReference param_vr[MAX_VARS], output_vr[MAX_VARS];
    double param_value[MAX_VARS];
    Input input[MAX_VARS];
} Options;

typedef struct {
    void *lib;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_initialization;
    fmi2ExitInitializationModeTYPE *exit_initialization;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FreeFMUstateTYPE *free_state;
    fmi2SerializedFMUstateSizeTYPE *serialized_size;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
    fmi2GetVersionTYPE *get_version;
    fmi2GetTypesPlatformTYPE *get_types_platform;
    fmi2Status worst; /* worst status seen so far; anything worse than fmi2Warning stops the run */
    FILE *out;        /* where the CSV goes */
} Fmu;

static const char *status_name(fmi2Status s)
{
    static const char *names[] = {"fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"};
    return (s >= 0 && s <= fmi2Pending) ? names[s] : "unknown status";
}

/* The FMU's messages: the message is a printf format (FMI 2.0, 2.1.5), the FMU passes its arguments. */
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] %s %s: ", instance ? instance : "?", status_name(status), category ? category : "");
    va_start(args, message);
    vfprintf(stderr, message ? message : "", args);
    va_end(args);
    fputc('\n', stderr);
}

static void usage(FILE *out)
{
    fputs("usage: fmu_host [options] FMU_DIR\n"
          "Run an extracted FMI 2.0 co-simulation FMU and print Real outputs as CSV.\n"
          "  FMU_DIR                folder of the extracted FMU (binaries/linux64/<id>.so, resources/)\n"
          "  --guid GUID            the guid of its modelDescription.xml (required)\n"
          "  --step H               communication step size in s (required)\n"
          "  --steps N              number of steps (required)\n"
          "  --start T0             start time in s (default 0)\n"
          "  --name NAME            instance name (default \"instance\")\n"
          "  --binary PATH          the FMU's shared library (default: the only .so in FMU_DIR/binaries/linux64)\n"
          "  --resources DIR        resources folder (default FMU_DIR/resources)\n"
          "  --param VR=VALUE       set a Real parameter before initialization (repeatable)\n"
          "  --input VR=VALUE       constant Real input, set before initialization and before every step\n"
          "  --input VR=V1@T1,V2@T2,...\n"
          "                         piecewise-constant input: Vi from time Ti on, 0 before T1 (repeatable)\n"
          "  --output VR[,VR...]    Real value references to print (repeatable)\n"
          "  --libpython PATH       dlopen this library with RTLD_GLOBAL before the FMU (as a host that embeds\n"
          "                         Python would; the FMU's shim then uses that Python)\n"
          "  --csv FILE             write the CSV to FILE instead of stdout (required for each FMU with --next)\n"
          "  --query                print fmi2GetVersion, fmi2GetTypesPlatform and whether a libpython is in the\n"
          "                         process, without instantiating (--guid, --step, --steps not needed)\n"
          "  --state-check K        after step K save the FMU state, finish, restore it (directly, then through\n"
          "                         serialization), rerun and require bit-identical outputs (exit 3 if not)\n"
          "  --next                 what follows is the next FMU of the same process: options, then its FMU_DIR\n",
          out);
}

static int fail_usage(const char *what, const char *arg)
{
    if (*arg)
        fprintf(stderr, "fmu_host: %s: '%s' (see --help)\n", what, arg);
    else
        fprintf(stderr, "fmu_host: %s (see --help)\n", what);
    return 2;
}

static int parse_double(const char *s, double *out)
{
    char *end;
    *out = strtod(s, &end);
    return end != s && *end == '\0';
}

static int parse_vr(const char *s, char **rest, fmi2ValueReference *vr)
{
    char *end;
    unsigned long v = strtoul(s, &end, 10);
    if (end == s || v > UINT_MAX)
        return 0;
    *vr = (fmi2ValueReference)v;
    *rest = end;
    return 1;
}

/* "VR=VALUE" */
static int parse_setting(const char *arg, fmi2ValueReference *vr, double *value)
{
    char *rest;
    return parse_vr(arg, &rest, vr) && *rest == '=' && parse_double(rest + 1, value);
}

/* "VR=VALUE" or "VR=V1@T1,V2@T2,..." */
static int parse_input(const char *arg, Input *in)
{
    char *rest, *copy, *item, *save = NULL;
    int ok = 1;
    if (!parse_vr(arg, &rest, &in->vr) || *rest != '=')
        return 0;
    in->n = 0;
    if (!strchr(rest + 1, '@')) {
        in->n = 1;
        in->time[0] = -1e300; /* constant: holds from the start */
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

static int parse_args(int argc, char **argv, Options *o)
{
    enum { GUID = 1, STEP, STEPS, START, NAME, BINARY, RESOURCES, PARAM, INPUT, OUTPUT, LIBPYTHON, STATE, CSV, QUERY,
           HELP };
    static const struct option longopts[] = {
        {"guid", required_argument, 0, GUID},         {"step", required_argument, 0, STEP},
        {"steps", required_argument, 0, STEPS},       {"start", required_argument, 0, START},
        {"name", required_argument, 0, NAME},         {"binary", required_argument, 0, BINARY},
        {"resources", required_argument, 0, RESOURCES}, {"param", required_argument, 0, PARAM},
        {"input", required_argument, 0, INPUT},       {"output", required_argument, 0, OUTPUT},
        {"libpython", required_argument, 0, LIBPYTHON}, {"state-check", required_argument, 0, STATE},
        {"csv", required_argument, 0, CSV},           {"query", no_argument, 0, QUERY},
        {"help", no_argument, 0, HELP},               {0, 0, 0, 0}};
    int opt;
    double d;
    memset(o, 0, sizeof *o);
    o->name = "instance";
    o->steps = -1;
    o->state_check = -1;
    optind = 0; /* glibc: start over (parse_args runs once per FMU) */
    while ((opt = getopt_long(argc, argv, "", longopts, NULL)) != -1) {
        switch (opt) {
        case GUID: o->guid = optarg; break;
        case NAME: o->name = optarg; break;
        case BINARY: o->binary = optarg; break;
        case RESOURCES: o->resources = optarg; break;
        case LIBPYTHON: o->libpython = optarg; break;
        case CSV: o->csv = optarg; break;
        case QUERY: o->query = 1; break;
        case STEP:
            if (!parse_double(optarg, &o->h) || !(o->h > 0))
                return fail_usage("--step needs a positive number", optarg);
            break;
        case START:
            if (!parse_double(optarg, &o->t0))
                return fail_usage("--start needs a number", optarg);
            break;
        case STEPS:
        case STATE:
            if (!parse_double(optarg, &d) || d < 0 || d != (long)d)
                return fail_usage("expected a non-negative integer", optarg);
            *(opt == STEPS ? &o->steps : &o->state_check) = (long)d;
            break;
        case PARAM:
            if (o->nparam == MAX_VARS || !parse_setting(optarg, &o->param_vr[o->nparam], &o->param_value[o->nparam]))
                return fail_usage("--param expects VR=VALUE", optarg);
            o->nparam++;
            break;
        case INPUT:
            if (o->ninput == MAX_VARS || !parse_input(optarg, &o->input[o->ninput]))
                return fail_usage("--input expects VR=VALUE or VR=V1@T1,V2@T2,... with increasing times", optarg);
            o->ninput++;
            break;
        case OUTPUT:
            if (!parse_outputs(optarg, o))
                return fail_usage("--output expects VR[,VR...]", optarg);
            break;
        case HELP: usage(stdout); exit(0);
        default: usage(stderr); return 2;
        }
    }
    if (optind != argc - 1)
        return fail_usage("expected exactly one FMU_DIR", optind < argc ? argv[optind] : "");
    o->fmu_dir = argv[optind];
    if (o->query)
        return 0;
    if (!o->guid || o->h <= 0 || o->steps < 0)
        return fail_usage("--guid, --step and --steps are required", "");
    if (o->state_check > o->steps)
        return fail_usage("--state-check K needs K <= --steps", "");
    return 0;
}

/* The only *.so in FMU_DIR/binaries/linux64, in a malloc'ed string (NULL if none or several). */
static char *find_binary(const char *fmu_dir)
{
    char dir[PATH_MAX], *found = NULL;
    struct dirent *e;
    DIR *d;
    int n = 0;
    snprintf(dir, sizeof dir, "%s/binaries/linux64", fmu_dir);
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

/* file:///abs/path with RFC 3986 percent-encoding; three slashes: "file:/abs" crashes pythonfmu FMUs. */
static char *resource_uri(const char *dir)
{
    char abs[PATH_MAX], *uri, *p;
    if (!realpath(dir, abs))
        return NULL;
    uri = malloc(strlen("file://") + 3 * strlen(abs) + 2);
    p = uri + sprintf(uri, "file://");
    for (const unsigned char *s = (const unsigned char *)abs; *s; s++) {
        if ((*s >= 'a' && *s <= 'z') || (*s >= 'A' && *s <= 'Z') || (*s >= '0' && *s <= '9') || strchr("/-._~", *s))
            *p++ = (char)*s;
        else
            p += sprintf(p, "%%%02X", *s);
    }
    *p = '\0';
    return uri;
}

static void *symbol(Fmu *f, const char *name, int *missing)
{
    void *s = dlsym(f->lib, name);
    if (!s) {
        fprintf(stderr, "fmu_host: the FMU binary does not export %s\n", name);
        *missing = 1;
    }
    return s;
}

static int load_fmu(Fmu *f, const char *path, const char *libpython)
{
    int missing = 0;
    memset(f, 0, sizeof *f);
    f->out = stdout;
    /* A host that embeds Python itself: its libpython is global before the FMU loads. */
    if (libpython && !dlopen(libpython, RTLD_NOW | RTLD_GLOBAL)) {
        fprintf(stderr, "fmu_host: cannot load %s: %s\n", libpython, dlerror());
        return 0;
    }
    if (!(f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL))) {
        fprintf(stderr, "fmu_host: cannot load %s: %s\n", path, dlerror());
        return 0;
    }
    f->instantiate = (fmi2InstantiateTYPE *)symbol(f, "fmi2Instantiate", &missing);
    f->free_instance = (fmi2FreeInstanceTYPE *)symbol(f, "fmi2FreeInstance", &missing);
    f->setup_experiment = (fmi2SetupExperimentTYPE *)symbol(f, "fmi2SetupExperiment", &missing);
    f->enter_initialization = (fmi2EnterInitializationModeTYPE *)symbol(f, "fmi2EnterInitializationMode", &missing);
    f->exit_initialization = (fmi2ExitInitializationModeTYPE *)symbol(f, "fmi2ExitInitializationMode", &missing);
    f->terminate = (fmi2TerminateTYPE *)symbol(f, "fmi2Terminate", &missing);
    f->set_real = (fmi2SetRealTYPE *)symbol(f, "fmi2SetReal", &missing);
    f->get_real = (fmi2GetRealTYPE *)symbol(f, "fmi2GetReal", &missing);
    f->do_step = (fmi2DoStepTYPE *)symbol(f, "fmi2DoStep", &missing);
    f->get_state = (fmi2GetFMUstateTYPE *)symbol(f, "fmi2GetFMUstate", &missing);
    f->set_state = (fmi2SetFMUstateTYPE *)symbol(f, "fmi2SetFMUstate", &missing);
    f->free_state = (fmi2FreeFMUstateTYPE *)symbol(f, "fmi2FreeFMUstate", &missing);
    f->serialized_size = (fmi2SerializedFMUstateSizeTYPE *)symbol(f, "fmi2SerializedFMUstateSize", &missing);
    f->serialize = (fmi2SerializeFMUstateTYPE *)symbol(f, "fmi2SerializeFMUstate", &missing);
    f->deserialize = (fmi2DeSerializeFMUstateTYPE *)symbol(f, "fmi2DeSerializeFMUstate", &missing);
    f->get_version = (fmi2GetVersionTYPE *)symbol(f, "fmi2GetVersion", &missing);
    f->get_types_platform = (fmi2GetTypesPlatformTYPE *)symbol(f, "fmi2GetTypesPlatform", &missing);
    return !missing;
}

static int ok(Fmu *f, fmi2Status s, const char *call, double t)
{
    if (s > f->worst)
        f->worst = s;
    if (s > fmi2Warning) {
        fprintf(stderr, "fmu_host: %s returned %s at t = %.17g s\n", call, status_name(s), t);
        return 0;
    }
    return 1;
}

static int set_inputs(Fmu *f, const Options *o, double t)
{
    fmi2ValueReference vr[MAX_VARS];
    double v[MAX_VARS];
    if (o->ninput == 0)
        return 1;
    for (int i = 0; i < o->ninput; i++) {
        vr[i] = o->input[i].vr;
        v[i] = input_value(&o->input[i], t);
    }
    return ok(f, f->set_real(f->c, vr, (size_t)o->ninput, v), "fmi2SetReal (inputs)", t);
}

static void print_row(FILE *out, double t, const double *y, int n)
{
    fprintf(out, "%.17g", t);
    for (int i = 0; i < n; i++)
        fprintf(out, ",%.17g", y[i]);
    fputc('\n', out);
}

/* Steps k = from .. to-1 (time t0 + k*h on the integer counter); outputs after each step go to rows (if not NULL)
 * and to stdout (if print). */
static int run_steps(Fmu *f, const Options *o, long from, long to, double *rows, int print)
{
    double y[MAX_VARS];
    for (long k = from; k < to; k++) {
        double t = o->t0 + (double)k * o->h, t_next = o->t0 + (double)(k + 1) * o->h;
        if (!set_inputs(f, o, t) || !ok(f, f->do_step(f->c, t, t_next - t, fmi2True), "fmi2DoStep", t))
            return 0;
        if (o->noutput && !ok(f, f->get_real(f->c, o->output_vr, (size_t)o->noutput, y), "fmi2GetReal", t_next))
            return 0;
        if (rows)
            memcpy(rows + (size_t)(k - from) * (size_t)o->noutput, y, sizeof(double) * (size_t)o->noutput);
        if (print)
            print_row(f->out, t_next, y, o->noutput);
    }
    return 1;
}

static int same_rows(const double *a, const double *b, const Options *o, const char *how)
{
    size_t n = (size_t)(o->steps - o->state_check) * (size_t)o->noutput;
    for (size_t i = 0; i < n; i++) {
        if (memcmp(&a[i], &b[i], sizeof(double)) != 0) {
            long k = o->state_check + 1 + (long)(i / (size_t)o->noutput);
            fprintf(stderr, "fmu_host: state check (%s): output vr %u differs at t = %.17g s: %.17g != %.17g\n", how,
                    o->output_vr[i % (size_t)o->noutput], o->t0 + (double)k * o->h, a[i], b[i]);
            return 0;
        }
    }
    fprintf(stderr, "fmu_host: state check (%s): %ld steps after t = %.17g s identical\n", how,
            o->steps - o->state_check, o->t0 + (double)o->state_check * o->h);
    return 1;
}

/* Returns 0 ok, 1 FMI failure, 3 mismatch. Called after step K with the original run printed up to K. */
static int state_check(Fmu *f, const Options *o)
{
    long k = o->state_check, n = o->steps - k;
    double t = o->t0 + (double)k * o->h;
    size_t size = 0, cells = (size_t)(n > 0 ? n : 1) * (size_t)(o->noutput ? o->noutput : 1);
    double *first = calloc(cells, sizeof(double)), *again = calloc(cells, sizeof(double));
    fmi2FMUstate state = NULL;
    fmi2Byte *bytes = NULL;
    int rc = 1;

    if (!ok(f, f->get_state(f->c, &state), "fmi2GetFMUstate", t) || !run_steps(f, o, k, o->steps, first, 1))
        goto done;
    if (!ok(f, f->set_state(f->c, state), "fmi2SetFMUstate", t) || !run_steps(f, o, k, o->steps, again, 0))
        goto done;
    if (!same_rows(first, again, o, "get/set")) {
        rc = 3;
        goto done;
    }
    if (!ok(f, f->serialized_size(f->c, state, &size), "fmi2SerializedFMUstateSize", t))
        goto done;
    bytes = malloc(size ? size : 1);
    if (!ok(f, f->serialize(f->c, state, bytes, size), "fmi2SerializeFMUstate", t) ||
        !ok(f, f->free_state(f->c, &state), "fmi2FreeFMUstate", t))
        goto done;
    state = NULL;
    if (!ok(f, f->deserialize(f->c, bytes, size, &state), "fmi2DeSerializeFMUstate", t) ||
        !ok(f, f->set_state(f->c, state), "fmi2SetFMUstate (deserialized)", t) ||
        !run_steps(f, o, k, o->steps, again, 0))
        goto done;
    rc = same_rows(first, again, o, "serialized, freed, deserialized") ? 0 : 3;
    fprintf(stderr, "fmu_host: serialized FMU state: %zu bytes\n", size);
done:
    if (state)
        f->free_state(f->c, &state);
    free(bytes);
    free(first);
    free(again);
    return rc;
}

/* Instantiate and initialize; print the header and the row at t0. 0 on success, else the exit status. */
static int start(Fmu *f, const Options *o, const char *uri)
{
    /* static: FMI 2.0 lets the FMU keep the pointer for the instance's whole life */
    static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    double y[MAX_VARS], t_stop = o->t0 + (double)o->steps * o->h;

    f->c = f->instantiate(o->name, fmi2CoSimulation, o->guid, uri, &cb, fmi2False, fmi2True);
    if (!f->c) {
        fprintf(stderr, "fmu_host: fmi2Instantiate failed (resource URI %s)\n", uri);
        f->worst = fmi2Fatal;
        return 1;
    }
    if (o->nparam && !ok(f, f->set_real(f->c, o->param_vr, (size_t)o->nparam, o->param_value), "fmi2SetReal (params)", o->t0))
        return 1;
    if (!ok(f, f->setup_experiment(f->c, fmi2False, 0.0, o->t0, fmi2True, t_stop), "fmi2SetupExperiment", o->t0) ||
        !ok(f, f->enter_initialization(f->c), "fmi2EnterInitializationMode", o->t0) || !set_inputs(f, o, o->t0) ||
        !ok(f, f->exit_initialization(f->c), "fmi2ExitInitializationMode", o->t0))
        return 1;
    if (o->noutput && !ok(f, f->get_real(f->c, o->output_vr, (size_t)o->noutput, y), "fmi2GetReal", o->t0))
        return 1;
    fprintf(f->out, "time");
    for (int i = 0; i < o->noutput; i++)
        fprintf(f->out, ",%u", o->output_vr[i]);
    fputc('\n', f->out);
    print_row(f->out, o->t0, y, o->noutput);
    return 0;
}

static int finish(Fmu *f, const Options *o)
{
    return ok(f, f->terminate(f->c), "fmi2Terminate", o->t0 + (double)o->steps * o->h) ? 0 : 1;
}

/* Instantiate, initialize, step, terminate: returns the exit status (the instance is freed by the caller). */
static int simulate(Fmu *f, const Options *o, const char *uri)
{
    int rc = start(f, o, uri);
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
    return finish(f, o);
}

/* --query: what the binary answers before any instance exists, and whether that needed Python. */
static int query(Fmu *f)
{
    printf("fmi2GetVersion=%s\n", f->get_version());
    printf("fmi2GetTypesPlatform=%s\n", f->get_types_platform());
    printf("libpython in process=%s\n", dlsym(RTLD_DEFAULT, "Py_IsInitialized") ? "yes" : "no");
    return 0;
}

/* One FMU of the process: its options, binary, resource URI and loaded library. */
typedef struct {
    Options o;
    Fmu f;
    char *binary, *uri;
    int loaded;
} Run;

static int prepare(Run *r)
{
    char res[PATH_MAX];
    const Options *o = &r->o;
    r->binary = o->binary ? strdup(o->binary) : find_binary(o->fmu_dir);
    if (!r->binary) {
        fprintf(stderr, "fmu_host: no single .so in %s/binaries/linux64; pass --binary\n", o->fmu_dir);
        return 1;
    }
    snprintf(res, sizeof res, "%s/resources", o->fmu_dir);
    r->uri = resource_uri(o->resources ? o->resources : res);
    if (!r->uri) {
        fprintf(stderr, "fmu_host: resources folder %s not found\n", o->resources ? o->resources : res);
        return 1;
    }
    if (!(r->loaded = load_fmu(&r->f, r->binary, o->libpython)))
        return 1;
    if (o->csv && !(r->f.out = fopen(o->csv, "w"))) {
        fprintf(stderr, "fmu_host: cannot write %s\n", o->csv);
        return 1;
    }
    return 0;
}

/* Free the instance (not after fmi2Fatal: FMI 2.0, 2.1.3), close the CSV, dlclose. Returns rc or a new failure. */
static int release(Run *r, int rc)
{
    if (r->loaded) {
        if (r->f.c && r->f.worst != fmi2Fatal)
            r->f.free_instance(r->f.c);
        if (r->f.out && r->f.out != stdout)
            fclose(r->f.out);
        if (dlclose(r->f.lib) != 0) {
            fprintf(stderr, "fmu_host: dlclose failed: %s\n", dlerror());
            rc = rc ? rc : 1;
        }
    }
    free(r->binary);
    free(r->uri);
    return rc;
}

/* Several FMUs in one process: all loaded, then all started, stepped in lockstep (FMU by FMU within a step), and
 * terminated; no data flows between them. The first failure stops the run. */
static int simulate_all(Run *runs, int n)
{
    long longest = 0;
    for (int i = 0; i < n; i++) {
        int rc = start(&runs[i].f, &runs[i].o, runs[i].uri);
        if (rc)
            return rc;
        longest = runs[i].o.steps > longest ? runs[i].o.steps : longest;
    }
    for (long k = 0; k < longest; k++)
        for (int i = 0; i < n; i++)
            if (k < runs[i].o.steps && !run_steps(&runs[i].f, &runs[i].o, k, k + 1, NULL, 1))
                return 1;
    for (int i = 0; i < n; i++)
        if (finish(&runs[i].f, &runs[i].o))
            return 1;
    return 0;
}

#define MAX_FMUS 16

/* Split argv at "--next" into one argument vector per FMU (each starting with the program name). */
static int split_groups(int argc, char **argv, char **groups[MAX_FMUS], int counts[MAX_FMUS])
{
    int n = 0;
    for (int i = 1; i <= argc; i++) {
        if (i == argc || strcmp(argv[i], "--next") == 0) {
            if (n == MAX_FMUS)
                return -1;
            n++;
            continue;
        }
        if (!groups[n]) {
            groups[n] = calloc((size_t)argc + 1, sizeof(char *));
            groups[n][counts[n]++] = argv[0];
        }
        groups[n][counts[n]++] = argv[i];
    }
    return n;
}

int main(int argc, char **argv)
{
    char **groups[MAX_FMUS] = {0};
    int counts[MAX_FMUS] = {0}, n = split_groups(argc, argv, groups, counts), rc = 0;
    Run *runs = calloc(MAX_FMUS, sizeof(Run));
    if (n < 0)
        return fail_usage("too many FMUs (--next)", "");
    for (int i = 0; i < n && !rc; i++) {
        char *empty[] = {argv[0], NULL};
        rc = groups[i] ? parse_args(counts[i], groups[i], &runs[i].o) : parse_args(1, empty, &runs[i].o);
        if (!rc && n > 1 && (!runs[i].o.csv || runs[i].o.state_check >= 0 || runs[i].o.query))
            rc = fail_usage("with --next every FMU needs --csv, and --state-check/--query are for one FMU", "");
    }
    if (rc)
        return rc;
    setvbuf(stdout, NULL, _IOLBF, 0); /* rows reach the reader as they are computed */
    for (int i = 0; i < n && !rc; i++)
        rc = prepare(&runs[i]);
    if (!rc && n == 1)
        rc = runs[0].o.query ? query(&runs[0].f) : simulate(&runs[0].f, &runs[0].o, runs[0].uri);
    else if (!rc)
        rc = simulate_all(runs, n);
    for (int i = n - 1; i >= 0; i--) {
        rc = release(&runs[i], rc);
        free(groups[i]);
    }
    fflush(stdout);
    free(runs);
    return rc;
}
