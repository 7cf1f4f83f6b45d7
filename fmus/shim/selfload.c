/*
 * selfload: the FMU binary a host loads (binaries/linux64/<id>.so), in front of pythonfmu's own binary.
 *
 * pythonfmu's binary leaves every Py_* symbol to the process, so a host that is not a Python process and loads
 * the FMU with dlopen(RTLD_NOW | RTLD_LOCAL) fails ("undefined symbol: _Py_NoneStruct"); and its bare
 * Py_Initialize() takes the standard library of whatever python3 comes first on PATH. This shim, on the first
 * instantiation, finds a libpython of the Python version the FMU was made for, loads it with RTLD_GLOBAL (so
 * that compiled extension modules, the standard library's and numpy's, resolve their symbols), starts the
 * interpreter with its home set (unless the process already runs one), runs the FMU's bootstrap (numpy on
 * sys.path), then loads the original binary, binaries/linux64/pythonfmu/<id>.so, with RTLD_LOCAL and forwards
 * every FMI call to it, but for the real gets and sets of a slave that offers its attribute table (the fast path
 * below). GetVersion (and the edition's other instance-free queries) are answered here, before any Python
 * exists. With no usable Python, instantiation fails with one message naming what was searched; the shim
 * never exits the host.
 *
 * Search order for libpython (the first that works wins; docs/other-tools.md):
 *   1. one already in the process (a Python host: fmpy, libcosimpy): its interpreter's home is left alone;
 *   2. COSIM_LIBPYTHON, a path to a libpython .so (an explicit choice: a failure here is final);
 *   3. the FMU's own runtime, binaries/linux64/python/lib/libpythonX.Y.so.1.0, home binaries/linux64/python;
 *   4. the build interpreter's, recorded in binaries/linux64/pythonfmu/selfload.cfg (libpython=, home=);
 *   5. the system's libpythonX.Y.so.1.0, found by the dynamic loader.
 * COSIM_PYTHONHOME, when set, is the home for 2-5; otherwise 2 and 5 derive the home from where the library
 * lives (the first of its folder and the two above it holding lib/pythonX.Y/os.py). A libpython of another
 * major.minor version is refused. The interpreter the shim starts is never finalized (as in a Python host).
 *
 * Build (fmus/selfload.py does this, with fixed flags for byte-identical output):
 *     cc -std=c11 -O2 -fPIC -shared -fvisibility=hidden -DSELFLOAD_FMI=2 -o shim.so selfload.c -ldl -lpthread
 * SELFLOAD_FMI selects the edition header (fmi2.h: the FMI 2.0 functions); SELFLOAD_PYTHON the default Python
 * version when selfload.cfg names none.
 */

#define _GNU_SOURCE

#include <ctype.h>
#include <dlfcn.h>
#include <limits.h>
#include <link.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <wchar.h>

#define SELFLOAD_EXPORT __attribute__((visibility("default")))

#ifndef SELFLOAD_FMI
#define SELFLOAD_FMI 2
#endif
#if SELFLOAD_FMI == 2
#define SELFLOAD_EDITION "fmi2.h"
#elif SELFLOAD_FMI == 3
#define SELFLOAD_EDITION "fmi3.h" /* binaries/x86_64-linux of an FMI 3.0 FMU, in front of pythonfmu3's binary */
#else
#error "SELFLOAD_FMI: the editions are 2 (fmi2.h) and 3 (fmi3.h)"
#endif
#include SELFLOAD_EDITION

#ifndef SELFLOAD_PYTHON
#define SELFLOAD_PYTHON "3.11"
#endif

#define ORIGINAL_DIR "pythonfmu" /* under binaries/linux64: pythonfmu's binary, selfload.cfg, bootstrap.py */
#define RUNTIME_DIR "python"     /* under binaries/linux64: an FMU's own Python runtime, when it carries one */
#define MESSAGE_MAX 8192

/* ------------------------------------------------------------------------------------- the original binary */

#define DECLARE_FORWARD(name, params, args) SELFLOAD_STATUS(*name) params;
#define DECLARE_SPECIAL(ret, name, params) ret(*name) params;
static struct {
    SELFLOAD_FORWARDED(DECLARE_FORWARD)
    SELFLOAD_SPECIAL(DECLARE_SPECIAL)
} original;

#define SLOT_FORWARD(name, params, args) {#name, (void **)&original.name},
#define SLOT_SPECIAL(ret, name, params) {#name, (void **)&original.name},
static const struct {
    const char *name;
    void **slot;
} slots[] = {SELFLOAD_FORWARDED(SLOT_FORWARD) SELFLOAD_SPECIAL(SLOT_SPECIAL)};

static void fast_forget(void *c);
static int fast_count; /* instances with a fast path (a hint read without the GIL; changed with it) */

/* A forwarded call that fails (error, fatal) ends the instance's fast path: pythonfmu has then released its
 * references to the Python slave, and from there on every call goes to pythonfmu as it would without the shim. */
#define DEFINE_FORWARD(name, params, args)                                                                          \
    SELFLOAD_EXPORT SELFLOAD_STATUS name params                                                                     \
    {                                                                                                               \
        SELFLOAD_STATUS st = original.name ? original.name args : SELFLOAD_ERROR;                                   \
        if (st >= SELFLOAD_ERROR && fast_count)                                                                     \
            fast_forget(c);                                                                                         \
        return st;                                                                                                  \
    }
SELFLOAD_FORWARDED(DEFINE_FORWARD)

/* ---------------------------------------------------------------------------------------------- state */

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static int ready;                 /* Python runs and the original binary is loaded */
static char self_dir[PATH_MAX];   /* binaries/linux64 of this FMU, absolute */
static char model_id[NAME_MAX];   /* this file's name without ".so" */
static char problem[MESSAGE_MAX]; /* the message of the last failed preparation */

typedef struct {
    char python[16]; /* major.minor */
    char libpython[PATH_MAX];
    char home[PATH_MAX];
} Config;

/* The libpython functions the shim calls (CPython's stable C API; PyGILState_STATE is an int-sized enum). */
typedef struct {
    int (*IsInitialized)(void);
    const char *(*GetVersion)(void);
    void (*SetPythonHome)(const wchar_t *);
    void (*SetProgramName)(const wchar_t *);
    wchar_t *(*DecodeLocale)(const char *, size_t *);
    void (*InitializeEx)(int);
    void *(*SaveThread)(void);
    int (*GILStateEnsure)(void);
    void (*GILStateRelease)(int);
    void *(*DictNew)(void);
    int (*DictSetItemString)(void *, const char *, void *);
    void *(*DictGetItemString)(void *, const char *);
    void *(*DecodeFSDefault)(const char *);
    const char *(*AsUTF8)(void *);
    void *(*RunStringFlags)(const char *, int, void *, void *, void *);
    void (*ErrClear)(void);
    void (*DecRef)(void *);
} PyApi;

typedef struct {
    char text[MESSAGE_MAX / 2];
} Report; /* what was searched, "; "-separated */

/* Where this library lives, found once at load time (the host's working directory may change later). */
__attribute__((constructor)) static void locate_self(void)
{
    Dl_info info;
    char path[PATH_MAX], *slash, *dot;
    if (!dladdr((void *)&locate_self, &info) || !info.dli_fname)
        return;
    if (!realpath(info.dli_fname, path))
        snprintf(path, sizeof path, "%s", info.dli_fname);
    slash = strrchr(path, '/');
    snprintf(model_id, sizeof model_id, "%s", slash ? slash + 1 : path);
    if ((dot = strrchr(model_id, '.')) && strcmp(dot, ".so") == 0)
        *dot = '\0';
    if (slash) {
        *slash = '\0';
        snprintf(self_dir, sizeof self_dir, "%s", path);
    }
}

void selfload_log_stderr(const char *message) { fprintf(stderr, "%s\n", message); }

static void note(Report *r, const char *fmt, ...)
{
    size_t used = strlen(r->text);
    va_list args;
    if (used && used + 2 < sizeof r->text)
        used += (size_t)snprintf(r->text + used, sizeof r->text - used, "; ");
    va_start(args, fmt);
    if (used < sizeof r->text)
        vsnprintf(r->text + used, sizeof r->text - used, fmt, args);
    va_end(args);
}

static int is_file(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && S_ISREG(st.st_mode);
}

/* selfload.cfg: "key=value" lines, '#' comments; missing file or keys leave the defaults. */
static void read_config(Config *cfg)
{
    char path[PATH_MAX + 32], line[PATH_MAX + 32];
    FILE *f;
    memset(cfg, 0, sizeof *cfg);
    snprintf(cfg->python, sizeof cfg->python, "%s", SELFLOAD_PYTHON);
    snprintf(path, sizeof path, "%s/%s/selfload.cfg", self_dir, ORIGINAL_DIR);
    if (!(f = fopen(path, "r")))
        return;
    while (fgets(line, sizeof line, f)) {
        char *eq = strchr(line, '='), *end = line + strcspn(line, "\r\n");
        *end = '\0';
        if (line[0] == '#' || !eq)
            continue;
        *eq = '\0';
        if (strcmp(line, "python") == 0)
            snprintf(cfg->python, sizeof cfg->python, "%s", eq + 1);
        else if (strcmp(line, "libpython") == 0)
            snprintf(cfg->libpython, sizeof cfg->libpython, "%s", eq + 1);
        else if (strcmp(line, "home") == 0)
            snprintf(cfg->home, sizeof cfg->home, "%s", eq + 1);
    }
    fclose(f);
}

static int has_stdlib(const char *home, const char *python)
{
    char path[PATH_MAX + 64];
    snprintf(path, sizeof path, "%s/lib/python%s/os.py", home, python);
    return is_file(path);
}

/* The home of a libpython file: its folder or one of the two above it, the first holding lib/pythonX.Y/os.py. */
static int derive_home(const char *library, const char *python, char *home)
{
    char dir[PATH_MAX], *slash;
    if (!realpath(library, dir))
        snprintf(dir, sizeof dir, "%s", library);
    for (int up = 0; up < 3; up++) {
        if (!(slash = strrchr(dir, '/')) || slash == dir)
            return 0;
        *slash = '\0';
        if (has_stdlib(dir, python)) {
            snprintf(home, PATH_MAX, "%s", dir);
            return 1;
        }
    }
    return 0;
}

static int resolve_api(void *handle, PyApi *py)
{
#define RESOLVE(field, symbol) ((*(void **)&py->field = dlsym(handle, symbol)) != NULL)
    return RESOLVE(IsInitialized, "Py_IsInitialized") && RESOLVE(GetVersion, "Py_GetVersion") &&
           RESOLVE(SetPythonHome, "Py_SetPythonHome") && RESOLVE(SetProgramName, "Py_SetProgramName") &&
           RESOLVE(DecodeLocale, "Py_DecodeLocale") && RESOLVE(InitializeEx, "Py_InitializeEx") &&
           RESOLVE(SaveThread, "PyEval_SaveThread") && RESOLVE(GILStateEnsure, "PyGILState_Ensure") &&
           RESOLVE(GILStateRelease, "PyGILState_Release") && RESOLVE(DictNew, "PyDict_New") &&
           RESOLVE(DictSetItemString, "PyDict_SetItemString") &&
           RESOLVE(DictGetItemString, "PyDict_GetItemString") &&
           RESOLVE(DecodeFSDefault, "PyUnicode_DecodeFSDefault") && RESOLVE(AsUTF8, "PyUnicode_AsUTF8") &&
           RESOLVE(RunStringFlags, "PyRun_StringFlags") && RESOLVE(ErrClear, "PyErr_Clear") &&
           RESOLVE(DecRef, "Py_DecRef");
#undef RESOLVE
}

/* "3.12.1" of Py_GetVersion()'s "3.12.1 (main, ...)" */
static const char *version_number(const char *version, char *out, size_t size)
{
    snprintf(out, size, "%.*s", version ? (int)strcspn(version, " ") : 1, version ? version : "?");
    return out;
}

static int version_matches(const char *version, const char *python)
{
    size_t n = strlen(python);
    return version && strncmp(version, python, n) == 0 && !isdigit((unsigned char)version[n]);
}

/* dlopen `library` (a path or a soname) globally, check its version; home: given, else derived. 1 on success. */
static int try_library(const char *origin, const char *library, const char *home_given, const Config *cfg,
                       Report *r, PyApi *py, char *home)
{
    struct link_map *map = NULL;
    void *handle;
    const char *path = library;
    if (strchr(library, '/') && !is_file(library)) {
        note(r, "%s %s: no such file", origin, library);
        return 0;
    }
    if (home_given && *home_given && !has_stdlib(home_given, cfg->python)) {
        note(r, "%s %s: its home %s has no lib/python%s/os.py", origin, library, home_given, cfg->python);
        return 0;
    }
    if (!(handle = dlopen(library, RTLD_NOW | RTLD_GLOBAL))) {
        note(r, "%s %s: %s", origin, library, dlerror());
        return 0;
    }
    if (dlinfo(handle, RTLD_DI_LINKMAP, &map) == 0 && map && map->l_name && *map->l_name)
        path = map->l_name;
    if (!resolve_api(handle, py) || !version_matches(py->GetVersion(), cfg->python)) {
        char v[32];
        note(r, "%s %s: Python %s, this FMU needs %s", origin, path,
             version_number(py->GetVersion ? py->GetVersion() : NULL, v, sizeof v), cfg->python);
        dlclose(handle);
        return 0;
    }
    if (home_given && *home_given)
        snprintf(home, PATH_MAX, "%s", home_given);
    else if (!derive_home(path, cfg->python, home)) {
        note(r, "%s %s: no standard library (lib/python%s/os.py) near it; set COSIM_PYTHONHOME", origin, path,
             cfg->python);
        dlclose(handle);
        return 0;
    }
    return 1;
}

/* Steps 2-5 of the search order. 1: found (py, home set); 0: not found (r says why); -1: an explicit override
 * failed (final). */
static int find_library(const Config *cfg, Report *r, PyApi *py, char *home)
{
    const char *lib = getenv("COSIM_LIBPYTHON"), *home_env = getenv("COSIM_PYTHONHOME");
    char path[PATH_MAX + 64], runtime[PATH_MAX + 16], soname[64];
    if (home_env && *home_env && !has_stdlib(home_env, cfg->python)) {
        note(r, "COSIM_PYTHONHOME=%s has no lib/python%s/os.py", home_env, cfg->python);
        return -1;
    }
    if (lib && *lib)
        return try_library("COSIM_LIBPYTHON", lib, home_env, cfg, r, py, home) ? 1 : -1;
    note(r, "COSIM_LIBPYTHON: not set");
    snprintf(runtime, sizeof runtime, "%s/%s", self_dir, RUNTIME_DIR);
    snprintf(path, sizeof path, "%s/lib/libpython%s.so.1.0", runtime, cfg->python);
    if (!is_file(path))
        note(r, "the FMU's own runtime %s: absent", path);
    else if (try_library("the FMU's own runtime", path, home_env && *home_env ? home_env : runtime, cfg, r, py, home))
        return 1;
    if (!*cfg->libpython)
        note(r, "the build's Python: not recorded");
    else if (try_library("the build's Python", cfg->libpython, home_env && *home_env ? home_env : cfg->home, cfg, r,
                         py, home))
        return 1;
    snprintf(soname, sizeof soname, "libpython%s.so.1.0", cfg->python);
    return try_library("the system's", soname, home_env, cfg, r, py, home) ? 1 : 0;
}

/* Run binaries/linux64/pythonfmu/bootstrap.py (if present) in a fresh namespace, with the GIL held. It sets
 * `error` to "" or to a message. Not imported: no module cache entry that a second FMU could pick up. */
static int run_bootstrap(const PyApi *py, char *message, size_t size)
{
    char path[PATH_MAX + 32], cfg[PATH_MAX + 32], name[NAME_MAX + 16];
    char *source;
    long length;
    void *globals, *result, *error;
    FILE *f;
    int ok = 1;
    snprintf(path, sizeof path, "%s/%s/bootstrap.py", self_dir, ORIGINAL_DIR);
    snprintf(cfg, sizeof cfg, "%s/%s/selfload.cfg", self_dir, ORIGINAL_DIR);
    snprintf(name, sizeof name, "_selfload_%s", model_id);
    if (!(f = fopen(path, "rb")))
        return 1;
    fseek(f, 0, SEEK_END);
    length = ftell(f);
    rewind(f);
    source = calloc((size_t)(length > 0 ? length : 0) + 1, 1);
    if (!source || fread(source, 1, (size_t)length, f) != (size_t)length) {
        fclose(f);
        free(source);
        snprintf(message, size, "cannot read %s", path);
        return 0;
    }
    fclose(f);
    globals = py->DictNew();
    py->DictSetItemString(globals, "__name__", py->DecodeFSDefault(name));
    py->DictSetItemString(globals, "__file__", py->DecodeFSDefault(path));
    py->DictSetItemString(globals, "config_path", py->DecodeFSDefault(cfg));
    result = py->RunStringFlags(source, 257 /* Py_file_input */, globals, globals, NULL);
    if (!result) {
        py->ErrClear();
        snprintf(message, size, "%s raised an exception", path);
        ok = 0;
    } else {
        const char *text;
        py->DecRef(result);
        error = py->DictGetItemString(globals, "error");
        text = error ? py->AsUTF8(error) : NULL;
        if (text && *text) {
            snprintf(message, size, "%s", text);
            ok = 0;
        }
        if (!text)
            py->ErrClear();
    }
    py->DecRef(globals);
    free(source);
    return ok;
}

/* Start the interpreter if nobody has (home and program name from the search), then run the bootstrap. */
static int start_python(const PyApi *py, const char *home, const Config *cfg, char *message, size_t size)
{
    static wchar_t *home_w, *program_w; /* Py_SetPythonHome keeps the pointers: never freed */
    int ok, gil;
    if (py->IsInitialized()) {
        gil = py->GILStateEnsure();
        ok = run_bootstrap(py, message, size);
        py->GILStateRelease(gil);
        return ok;
    }
    if (home && *home) {
        char program[PATH_MAX + 32];
        snprintf(program, sizeof program, "%s/bin/python%s", home, cfg->python);
        home_w = py->DecodeLocale(home, NULL);
        program_w = py->DecodeLocale(program, NULL);
        if (home_w)
            py->SetPythonHome(home_w);
        if (program_w) /* an absolute program name: CPython then never looks for python3 on PATH */
            py->SetProgramName(program_w);
    }
    py->InitializeEx(0); /* 0: leave the host's signal handlers alone */
    if (!py->IsInitialized()) {
        snprintf(message, size, "Python did not start (home %s)", home && *home ? home : "(its default)");
        return 0;
    }
    ok = run_bootstrap(py, message, size);
    py->SaveThread(); /* release the GIL: pythonfmu takes it with PyGILState_Ensure on any thread */
    return ok;
}

static int load_original(char *message, size_t size)
{
    char path[PATH_MAX + NAME_MAX + 32];
    void *handle;
    snprintf(path, sizeof path, "%s/%s/%s.so", self_dir, ORIGINAL_DIR, model_id);
    if (!(handle = dlopen(path, RTLD_NOW | RTLD_LOCAL))) {
        snprintf(message, size, "cannot load pythonfmu's binary: %s", dlerror());
        return 0;
    }
    for (size_t i = 0; i < sizeof slots / sizeof slots[0]; i++) {
        if (!(*slots[i].slot = dlsym(handle, slots[i].name))) {
            snprintf(message, size, "%s does not export %s", path, slots[i].name);
            return 0;
        }
    }
    return 1;
}

/* ---------------------------------------------------------------------------------------- the fast path
 *
 * pythonfmu answers fmi2GetReal/fmi2SetReal (FMI 3.0: fmi3GetFloat64/fmi3SetFloat64) by building a Python list
 * of the value references (and one of the values), calling the slave's get_real/set_real by name, converting
 * the result and flushing the log queue: 10-20 k instructions per call. A slave of this project keeps its Real
 * values as plain attributes in its instance dict, and its get_real/set_real (FastRealAccess, fmus/slave_common.py)
 * do nothing but read or write that dict. For such a slave the shim reads and writes the dict itself, with the
 * GIL held, running no Python code: the same values, no log message, status OK, as pythonfmu would give.
 *
 * How the shim learns of the slave: before it forwards an instantiation (or a reset, which makes a new Python
 * instance) it makes sure the dict sys._selfload_slaves exists and holds nothing for this thread; the slave's
 * __init__ (slave_common.offer_fast_access) leaves there, under its thread's identity, the tuple
 * (instance dict, names, settable, get hooks, set hooks, slave): names[vr] / settable[vr] is the attribute of
 * Real value reference vr that get / set may use (None: not that way), the hooks are the method names whose
 * instance-level override (a slave's temporary get_real of initialization mode) turns the fast path off for the
 * call. A slave that offers nothing (pythonfmu's own, a user's) is forwarded as before.
 *
 * Every call that is not plain falls back to pythonfmu, whole: a value reference without a name, an attribute
 * missing or not a float, an overridden hook, nValues != nvr, any C API failure. Setting stops before it writes
 * when a name is missing; a failure while writing forwards the whole call, which writes the same values again.
 */

#define FAST_REGISTRY "_selfload_slaves"
#define FAST_MAX 64 /* instances with a fast path per FMU binary; more are forwarded */

typedef struct {
    void *(*SysGetObject)(const char *);
    int (*SysSetObject)(const char *, void *);
    void *(*DictNew)(void);
    void *(*DictGetItem)(void *, void *);
    int (*DictSetItem)(void *, void *, void *);
    int (*DictDelItem)(void *, void *);
    void *(*LongFromUnsignedLong)(unsigned long);
    unsigned long (*ThreadGetIdent)(void);
    void *(*FloatFromDouble)(double);
    double (*FloatAsDouble)(void *);
    int (*IsInstance)(void *, void *);
    ssize_t (*TupleSize)(void *); /* Py_ssize_t */
    void *(*TupleGetItem)(void *, ssize_t);
    void (*ErrClear)(void);
    void (*IncRef)(void *);
    void (*DecRef)(void *);
    int (*GILStateEnsure)(void);
    void (*GILStateRelease)(int);
    void *FloatType, *UnicodeType, *None;
} FastApi;

typedef struct {
    void *component;                  /* the original binary's instance: the key */
    void *entry;                      /* the offered tuple (strong reference: keeps what it holds alive) */
    void *attrs, *names, *settable;   /* borrowed from entry */
    void *get_hooks, *set_hooks;      /* borrowed from entry */
    ssize_t n_names, n_settable;
} Fast;

static FastApi fpy;
static int fast_ready;     /* fpy resolved */
static Fast fast[FAST_MAX]; /* changed and read with the GIL held */

static void fast_api_init(void)
{
#define FAST_RESOLVE(field, symbol) ((*(void **)&fpy.field = dlsym(RTLD_DEFAULT, symbol)) != NULL)
    fast_ready = FAST_RESOLVE(SysGetObject, "PySys_GetObject") && FAST_RESOLVE(SysSetObject, "PySys_SetObject") &&
                 FAST_RESOLVE(DictNew, "PyDict_New") && FAST_RESOLVE(DictGetItem, "PyDict_GetItem") &&
                 FAST_RESOLVE(DictSetItem, "PyDict_SetItem") && FAST_RESOLVE(DictDelItem, "PyDict_DelItem") &&
                 FAST_RESOLVE(LongFromUnsignedLong, "PyLong_FromUnsignedLong") &&
                 FAST_RESOLVE(ThreadGetIdent, "PyThread_get_thread_ident") &&
                 FAST_RESOLVE(FloatFromDouble, "PyFloat_FromDouble") &&
                 FAST_RESOLVE(FloatAsDouble, "PyFloat_AsDouble") && FAST_RESOLVE(IsInstance, "PyObject_IsInstance") &&
                 FAST_RESOLVE(TupleSize, "PyTuple_Size") && FAST_RESOLVE(TupleGetItem, "PyTuple_GetItem") &&
                 FAST_RESOLVE(ErrClear, "PyErr_Clear") && FAST_RESOLVE(IncRef, "Py_IncRef") &&
                 FAST_RESOLVE(DecRef, "Py_DecRef") && FAST_RESOLVE(GILStateEnsure, "PyGILState_Ensure") &&
                 FAST_RESOLVE(GILStateRelease, "PyGILState_Release") && FAST_RESOLVE(FloatType, "PyFloat_Type") &&
                 FAST_RESOLVE(UnicodeType, "PyUnicode_Type") &&
                 FAST_RESOLVE(None, "_Py_NoneStruct");
#undef FAST_RESOLVE
}

/* The slot of instance c (NULL: a free slot), or NULL. */
static Fast *fast_find(void *c)
{
    for (int i = 0; i < FAST_MAX; i++)
        if (fast[i].component == c)
            return &fast[i];
    return NULL;
}

/* Drop the fast path of instance c (GIL held). */
static void fast_drop(void *c)
{
    Fast *f = c ? fast_find(c) : NULL;
    if (f) {
        fpy.DecRef(f->entry);
        memset(f, 0, sizeof *f);
        fast_count--;
    }
}

static void fast_forget(void *c)
{
    int gil;
    if (!fast_ready || !fast_count)
        return;
    gil = fpy.GILStateEnsure();
    fast_drop(c);
    fpy.GILStateRelease(gil);
}

/* This thread's key in sys._selfload_slaves (a new reference, or NULL). */
static void *fast_key(void) { return fpy.LongFromUnsignedLong(fpy.ThreadGetIdent()); }

/* Before an instantiation or reset through the original binary: the registry exists, this thread's slot is empty
 * (a slot a slave of another binary left would otherwise be taken for this one's); c's old fast path is gone. */
static void fast_expect(void *c)
{
    void *registry, *key;
    int gil;
    if (!fast_ready)
        return;
    gil = fpy.GILStateEnsure();
    fast_drop(c);
    registry = fpy.SysGetObject(FAST_REGISTRY);
    if (!registry) {
        void *fresh = fpy.DictNew();
        if (fresh) {
            fpy.SysSetObject(FAST_REGISTRY, fresh);
            fpy.DecRef(fresh);
        }
        registry = fpy.SysGetObject(FAST_REGISTRY);
    }
    if (registry && (key = fast_key())) {
        if (fpy.DictGetItem(registry, key))
            fpy.DictDelItem(registry, key);
        fpy.DecRef(key);
    }
    fpy.ErrClear();
    fpy.GILStateRelease(gil);
}

/* Is t a tuple of str and None only? (PyTuple_Size of anything but a tuple fails.) Checked once, so that a
 * lookup never hashes or compares anything but a str. */
static int fast_names(void *t)
{
    ssize_t n = t ? fpy.TupleSize(t) : -1;
    for (ssize_t i = 0; i < n; i++) {
        void *item = fpy.TupleGetItem(t, i);
        if (item != fpy.None && fpy.IsInstance(item, fpy.UnicodeType) != 1)
            return 0;
    }
    return n >= 0;
}

/* After a successful instantiation or reset: take the tuple this thread's slave offered, if any. */
static void fast_adopt(void *c)
{
    void *registry, *key, *entry = NULL;
    Fast *f = NULL;
    int gil;
    if (!fast_ready)
        return;
    gil = fpy.GILStateEnsure();
    registry = fpy.SysGetObject(FAST_REGISTRY); /* the slot is emptied even when the instantiation failed */
    if (registry && (key = fast_key())) {
        if ((entry = fpy.DictGetItem(registry, key))) {
            fpy.IncRef(entry);
            fpy.DictDelItem(registry, key);
        }
        fpy.DecRef(key);
    }
    if (c && entry && fpy.TupleSize(entry) == 6 && !fast_find(c))
        f = fast_find(NULL); /* a free slot */
    if (f) {
        f->attrs = fpy.TupleGetItem(entry, 0);
        f->names = fpy.TupleGetItem(entry, 1);
        f->settable = fpy.TupleGetItem(entry, 2);
        f->get_hooks = fpy.TupleGetItem(entry, 3);
        f->set_hooks = fpy.TupleGetItem(entry, 4);
        if (f->attrs && fast_names(f->names) && fast_names(f->settable) && fast_names(f->get_hooks) &&
            fast_names(f->set_hooks)) {
            f->n_names = fpy.TupleSize(f->names);
            f->n_settable = fpy.TupleSize(f->settable);
            f->component = c;
            f->entry = entry;
            entry = NULL;
            fast_count++;
        } else {
            memset(f, 0, sizeof *f);
        }
    }
    if (entry)
        fpy.DecRef(entry);
    fpy.ErrClear();
    fpy.GILStateRelease(gil);
}

/* fast_adopt(c), then c: for the instantiate functions. */
static void *fast_adopted(void *c)
{
    fast_adopt(c);
    return c;
}

/* Is one of the hooks overridden in the instance dict? */
static int fast_overridden(const Fast *f, void *hooks)
{
    ssize_t n = fpy.TupleSize(hooks);
    for (ssize_t i = 0; i < n; i++)
        if (fpy.DictGetItem(f->attrs, fpy.TupleGetItem(hooks, i)))
            return 1;
    return 0;
}

/* values[i] = attrs[names[vr[i]]] for every i; 1 if done, 0 to forward the call. */
static int fast_get(void *c, const unsigned int *vr, size_t n, double *values)
{
    Fast *f;
    int gil, done = 0;
    if (!fast_count || !c)
        return 0;
    gil = fpy.GILStateEnsure();
    if ((f = fast_find(c)) && !fast_overridden(f, f->get_hooks)) {
        size_t i = 0;
        for (; i < n; i++) {
            void *name, *value;
            if ((ssize_t)vr[i] >= f->n_names || (name = fpy.TupleGetItem(f->names, (ssize_t)vr[i])) == fpy.None ||
                !(value = fpy.DictGetItem(f->attrs, name)) || fpy.IsInstance(value, fpy.FloatType) != 1)
                break;
            values[i] = fpy.FloatAsDouble(value); /* a float (or subclass): its double, no Python code */
        }
        done = i == n;
    }
    fpy.ErrClear();
    fpy.GILStateRelease(gil);
    return done;
}

/* attrs[settable[vr[i]]] = values[i] for every i; 1 if done, 0 to forward the call (then nothing was written,
 * or the forwarded call writes the same values again). */
static int fast_set(void *c, const unsigned int *vr, size_t n, const double *values)
{
    Fast *f;
    int gil, done = 0;
    if (!fast_count || !c)
        return 0;
    gil = fpy.GILStateEnsure();
    if ((f = fast_find(c)) && !fast_overridden(f, f->set_hooks)) {
        size_t i = 0;
        for (; i < n; i++)
            if ((ssize_t)vr[i] >= f->n_settable || fpy.TupleGetItem(f->settable, (ssize_t)vr[i]) == fpy.None)
                break;
        done = i == n;
        for (i = 0; done && i < n; i++) {
            void *value = fpy.FloatFromDouble(values[i]);
            done = value && fpy.DictSetItem(f->attrs, fpy.TupleGetItem(f->settable, (ssize_t)vr[i]), value) == 0;
            if (value)
                fpy.DecRef(value);
        }
    }
    fpy.ErrClear();
    fpy.GILStateRelease(gil);
    return done;
}

/* Everything before the first instantiation, once per process (retried after a failure). NULL or a message. */
const char *selfload_prepare(void)
{
    Config cfg;
    PyApi py;
    Report r = {{0}};
    char home[PATH_MAX] = "", detail[MESSAGE_MAX / 2] = "";
    int found;
    pthread_mutex_lock(&lock);
    if (ready) {
        pthread_mutex_unlock(&lock);
        return NULL;
    }
    read_config(&cfg);
    memset(&py, 0, sizeof py);
    if (dlsym(RTLD_DEFAULT, "Py_GetVersion")) { /* 1: the process has a Python already */
        if (!resolve_api(RTLD_DEFAULT, &py) || !version_matches(py.GetVersion(), cfg.python)) {
            char v[32];
            snprintf(problem, sizeof problem,
                     "%s: this process already runs Python %s; this FMU needs Python %s in the host process",
                     model_id, version_number(py.GetVersion ? py.GetVersion() : NULL, v, sizeof v), cfg.python);
            pthread_mutex_unlock(&lock);
            return problem;
        }
        found = 2;
    } else {
        note(&r, "in the process: none");
        found = find_library(&cfg, &r, &py, home);
    }
    if (found <= 0) {
        snprintf(problem, sizeof problem,
                 "%s: no usable Python %s found (searched: %s). Install CPython %s with its shared library "
                 "(Debian/Ubuntu: apt install libpython%s), or set COSIM_LIBPYTHON to a libpython%s.so.1.0 "
                 "(and COSIM_PYTHONHOME to its prefix if it has no lib/python%s next to it)",
                 model_id, cfg.python, r.text, cfg.python, cfg.python, cfg.python, cfg.python);
    } else if (!start_python(&py, found == 2 ? NULL : home, &cfg, detail, sizeof detail) ||
               !load_original(detail, sizeof detail)) {
        snprintf(problem, sizeof problem, "%s: %s", model_id, detail);
    } else {
        ready = 1;
        fast_api_init();
    }
    pthread_mutex_unlock(&lock);
    return ready ? NULL : problem;
}

#define SELFLOAD_ENTRY_POINTS
#include SELFLOAD_EDITION
