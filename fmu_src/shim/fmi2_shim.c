/*
 * FMI 2.0 co-simulation shim: the binary binaries/linux64/<model>.so of our FMUs.
 *
 * pythonfmu's binary (shipped next to this one as SHIM_REAL_BINARY) is not linked to
 * libpython: it expects the Python C API in the host's global symbol scope, which only a
 * Python host provides. This shim makes the FMU load in any host:
 *
 *   1. on the first fmi2Instantiate it looks for the Python C API in the global scope
 *      (dlsym(RTLD_DEFAULT, "Py_IsInitialized")); a Python host (fmpy, libcosimpy, ...)
 *      already has it and nothing is loaded, so there is never a second interpreter;
 *   2. otherwise it dlopen()s libpython with RTLD_NOW | RTLD_GLOBAL: first the library of
 *      the interpreter that built the FMU (SHIM_LIBPYTHON, recorded by build_fmu.py),
 *      then its soname (SHIM_LIBPYTHON_SONAME) through the normal library search path, or
 *      the file named by the optional environment variable CUEING_FMU_LIBPYTHON.
 *      Global scope matters: C extension modules (math, numpy, ...) resolve PyFloat_Type
 *      and friends from it;
 *   3. it starts the interpreter if nobody has (Py_InitializeEx(0): no signal handlers;
 *      program name SHIM_PYTHON_EXECUTABLE, the base interpreter of the build environment)
 *      and never finalises it, so pythonfmu's binary finds it running and leaves it alone;
 *   4. it dlopen()s pythonfmu's binary (RTLD_NOW | RTLD_LOCAL, by absolute path next to
 *      this file) and forwards every FMI 2 function to it.
 *
 * Instances are wrapped: the shim passes its own logger to pythonfmu and keeps every
 * message of a call in a per-instance buffer; the buffer goes to the host's logger only
 * after pythonfmu's call has returned. pythonfmu calls the logger while a slave exception
 * is still pending in the interpreter (handle_py_exception drains the log queue before it
 * fetches the exception); a Python host's logger (an fmpy ctypes callback) running then
 * loses the message on Python 3.13 ("returned a result with an exception set"). After the
 * call, no exception is pending and the GIL is free.
 *
 * pythonfmu always runs with logging on (its own logger drops every message when the host
 * instantiates with loggingOn = fmi2False): the shim needs the messages to map the status
 * of the call, whatever the host's setting. The host's setting is applied here instead:
 * a message with status fmi2Warning or worse always reaches the host's logger (it
 * explains the status the call returns); an fmi2OK message only with logging on and its
 * category enabled (fmi2SetDebugLogging; no category list = all).
 *
 * Status mapping, from marker categories the slaves log in (fmu_src/fmu_common.py):
 *   SHIM_PARAMETER_CATEGORY: pythonfmu turns every Python exception into fmi2Fatal, but a
 *     call that failed because of a bad parameter returns fmi2Error, which is what FMI 2.0
 *     prescribes for an error confined to one instance; pythonfmu's own "Fatal py
 *     exception" report of that same exception is not passed on (the slave's message
 *     names the parameter);
 *   SHIM_STATE_CATEGORY: the same for a saved FMU state that the slave refused (nothing
 *     was changed in the instance);
 *   SHIM_WARNING_CATEGORY: the call computed everything it had to (e.g. a doStep that
 *     entered the slave's fault mode and computed the fault response to the end of the
 *     step) but something is wrong: fmi2OK becomes fmi2Warning. pythonfmu 0.7 can return
 *     only fmi2OK, fmi2Discard or fmi2Fatal from Python.
 *
 * Direct value access (the per-step fast path): right after pythonfmu's fmi2Instantiate
 * (and fmi2Reset, which makes a new Python instance) the shim asks the new slave, in the
 * same thread, for a table of its variables that live in numpy arrays
 * (CueingSlave._fmi2_fast_table in fmu_src/fmu_common.py: Real outputs and inputs,
 * Integer and Boolean outputs) and keeps a reference to those arrays. A fmi2GetReal,
 * fmi2GetInteger or fmi2GetBoolean whose value references are all in the table, and a
 * fmi2SetReal of inputs only, is then served here from that memory without entering
 * Python (fmi2OK, nothing logged, as pythonfmu's path would); any other call, or one with
 * a value reference outside the table, goes to pythonfmu unchanged. The slave keeps its
 * outputs in those buffers at the end of every call that changes them and reads its inputs
 * from those arrays, so both paths see the same values. CUEING_FMU_FAST_IO=0 in the
 * environment at instantiation switches the fast path off for that instance, also after
 * fmi2Reset (everything through pythonfmu).
 *
 * Direct doStep: a slave whose usual step is all compiled (CueingSlave._DIRECT_STEP) also
 * gives, as the third item of that table, the address of its direct step function in the
 * FMU's compiled kernels (cueing/kernels/_ckernels.c, "direct steps") and of its context,
 * a uint64 numpy array among the arrays referenced. fmi2DoStep calls that function first,
 * without Python and without the GIL; it returns 0 when it has done the step (fmi2OK, as
 * pythonfmu's path would return, nothing logged) and 1, having changed nothing, when the
 * step is not one it may do: the slave's Python policy did not arm it (first step after
 * initialisation, after fmi2SetFMUstate or a Python set, another step size), or the sample
 * needs the Python path (a fault, a message). Then pythonfmu's doStep runs as without it.
 * CUEING_FMU_DIRECT_STEP=0 at instantiation switches the direct step off (read by the
 * slave); CUEING_FMU_FAST_IO=0 switches it off with the direct value access.
 *
 * Neither library is ever dlclose()d: unloading pythonfmu's binary while its interpreter
 * state lives corrupts the heap.
 *
 * Windows (win64, cross-compiled with mingw-w64 by build_fmu.py; UNTESTED: no Windows
 * machine was available): the same steps with LoadLibrary/GetProcAddress. pythonfmu's
 * win64 binary imports python3.dll (the stable-ABI forwarder); the shim finds the Python
 * C API in an already loaded SHIM_LIBPYTHON_SONAME (python3.dll: a Python host), else
 * loads, by path, the first python3.dll of: CUEING_FMU_LIBPYTHON (a DLL), the Python of
 * CUEING_FMU_PYTHON_ENV, VIRTUAL_ENV, CONDA_PREFIX (DIR\python3.dll, or for a virtual
 * environment the "home" of DIR\pyvenv.cfg), the folder of python.exe on PATH; last
 * python3.dll through the DLL search path (no build environment is recorded: the win64
 * shim is cross-compiled). The interpreter's program name is python.exe next to the DLL
 * loaded (its standard library). It forwards to SHIM_REAL_BINARY (<model>.pythonfmu.dll)
 * next to itself.
 */
#ifdef _WIN32
#include <windows.h>
#else
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#endif
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <wchar.h>

#include "fmi2Functions.h"

#ifndef SHIM_REAL_BINARY
#error "build with -DSHIM_REAL_BINARY=\"<file name of pythonfmu's binary>\""
#endif
#ifndef SHIM_LIBPYTHON
#define SHIM_LIBPYTHON ""
#endif
#ifndef SHIM_PYTHON_EXECUTABLE
#define SHIM_PYTHON_EXECUTABLE ""
#endif
#ifndef SHIM_LIBPYTHON_SONAME
#define SHIM_LIBPYTHON_SONAME ""
#endif
#define SHIM_PARAMETER_CATEGORY "logParameterError"
#define SHIM_WARNING_CATEGORY "logFaultWarning"
#define SHIM_STATE_CATEGORY "logStateError"

/* ------------------------------------------------------------------ platform layer */
#ifdef _WIN32
typedef HMODULE Library;
static HMODULE python_library; /* the module holding the Python C API, once found */
#define DIR_SEPARATORS "\\/"

static const char *library_error(void)
{
    static char text[512];
    DWORD code = GetLastError();
    if (!FormatMessageA(FORMAT_MESSAGE_FROM_SYSTEM | FORMAT_MESSAGE_IGNORE_INSERTS, NULL, code,
                        0, text, sizeof text, NULL))
        snprintf(text, sizeof text, "error %lu", (unsigned long)code);
    return text;
}

static Library open_library(const char *path, int global)
{
    HMODULE h = LoadLibraryExA(path, NULL, strpbrk(path, "\\/") ? LOAD_WITH_ALTERED_SEARCH_PATH : 0);
    if (h && global)
        python_library = h;
    return h;
}

static void *library_symbol(Library h, const char *name) { return (void *)GetProcAddress(h, name); }

/* The Python C API of the process: an already loaded Python DLL (a Python host). */
static void *python_symbol(const char *name)
{
    if (!python_library && *SHIM_LIBPYTHON_SONAME)
        python_library = GetModuleHandleA(SHIM_LIBPYTHON_SONAME);
    return python_library ? (void *)GetProcAddress(python_library, name) : NULL;
}

/* DIR\python3.dll if it exists: DIR a Python installation or conda environment, or the
 * "home" (base Python) of DIR\pyvenv.cfg for a virtual environment. */
static int prefix_python_dll(const char *prefix, char *out, size_t size)
{
    char cfg[MAX_PATH], line[1024];
    FILE *f;
    int found = 0;

    if (!prefix || !*prefix)
        return 0;
    snprintf(out, size, "%s\\python3.dll", prefix);
    if (GetFileAttributesA(out) != INVALID_FILE_ATTRIBUTES)
        return 1;
    snprintf(cfg, sizeof cfg, "%s\\pyvenv.cfg", prefix);
    if (!(f = fopen(cfg, "r")))
        return 0;
    while (!found && fgets(line, sizeof line, f)) {
        char *p = line + strspn(line, " \t");
        size_t end;
        if (strncmp(p, "home", 4) != 0)
            continue;
        p += 4 + strspn(p + 4, " \t");
        if (*p++ != '=')
            continue;
        p += strspn(p, " \t");
        end = strcspn(p, "\r\n");
        while (end > 0 && (p[end - 1] == ' ' || p[end - 1] == '\t'))
            end--;
        p[end] = '\0';
        snprintf(out, size, "%s\\python3.dll", p);
        found = GetFileAttributesA(out) != INVALID_FILE_ATTRIBUTES;
    }
    fclose(f);
    return found;
}

/* The located Python DLLs to try, in the documented order (after CUEING_FMU_LIBPYTHON). */
static int python_candidates(const char **out)
{
    static char found[4][MAX_PATH];
    static const char *variables[] = {"CUEING_FMU_PYTHON_ENV", "VIRTUAL_ENV", "CONDA_PREFIX"};
    char exe[MAX_PATH], *name = NULL;
    DWORD got;
    int n = 0;

    for (int i = 0; i < 3; i++)
        if (prefix_python_dll(getenv(variables[i]), found[n], MAX_PATH))
            out[n] = found[n], n++;
    got = SearchPathA(NULL, "python.exe", NULL, MAX_PATH, exe, &name);
    /* 0: not found; >= MAX_PATH: the buffer was too small and exe/name are not set */
    if (got > 0 && got < MAX_PATH && name != NULL && name > exe) {
        name[-1] = '\0'; /* its folder */
        if (prefix_python_dll(exe, found[n], MAX_PATH))
            out[n] = found[n], n++;
    }
    return n;
}

/* python.exe next to the Python DLL loaded (Python derives its prefix from it). */
static int program_name(wchar_t *out, size_t size)
{
    wchar_t *slash;
    DWORD n = python_library ? GetModuleFileNameW(python_library, out, (DWORD)size) : 0;
    if (n == 0 || n >= size || !(slash = wcsrchr(out, L'\\')) || slash + 12 > out + size)
        return 0;
    wcscpy(slash + 1, L"python.exe");
    return 1;
}

static void own_file(char *out, size_t size)
{
    HMODULE self = NULL;
    out[0] = '\0';
    if (GetModuleHandleExA(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS |
                               GET_MODULE_HANDLE_EX_FLAG_UNCHANGED_REFCOUNT,
                           (LPCSTR)(void *)&own_file, &self)) {
        DWORD n = GetModuleFileNameA(self, out, (DWORD)size);
        if (n == 0 || n >= size)
            out[0] = '\0';
    }
}

static void load(void);
static INIT_ONCE load_once = INIT_ONCE_STATIC_INIT;
static BOOL CALLBACK load_callback(PINIT_ONCE once, PVOID parameter, PVOID *context)
{
    (void)once, (void)parameter, (void)context;
    load();
    return TRUE;
}
#define LOAD_ONCE() InitOnceExecuteOnce(&load_once, load_callback, NULL, NULL)

/* One-time initialisation of another function (the direct value access's Python API). */
typedef INIT_ONCE Once;
#define ONCE_INIT INIT_ONCE_STATIC_INIT
static BOOL CALLBACK once_callback(PINIT_ONCE once, PVOID parameter, PVOID *context)
{
    (void)once, (void)context;
    (*(void (**)(void))parameter)();
    return TRUE;
}
#define RUN_ONCE(flag, fn)                                                                 \
    do {                                                                                   \
        static void (*once_fn_)(void) = (fn);                                              \
        InitOnceExecuteOnce(&(flag), once_callback, (PVOID)&once_fn_, NULL);               \
    } while (0)
#else
typedef void *Library;
#define DIR_SEPARATORS "/"

static const char *library_error(void) { return dlerror(); }

static Library open_library(const char *path, int global)
{
    return dlopen(path, RTLD_NOW | (global ? RTLD_GLOBAL : RTLD_LOCAL));
}

static void *library_symbol(Library h, const char *name) { return dlsym(h, name); }

/* The Python C API of the process: the global symbol scope. */
static void *python_symbol(const char *name) { return dlsym(RTLD_DEFAULT, name); }

/* No located candidates: the build environment's libpython is recorded (SHIM_LIBPYTHON). */
static int python_candidates(const char **out) { (void)out; return 0; }

/* The recorded interpreter (Python derives its prefix from it). */
static int program_name(wchar_t *out, size_t size)
{
    return *SHIM_PYTHON_EXECUTABLE && mbstowcs(out, SHIM_PYTHON_EXECUTABLE, size - 1) != (size_t)-1;
}

static void own_file(char *out, size_t size)
{
    Dl_info info;
    out[0] = '\0';
    if (dladdr((void *)&own_file, &info) && info.dli_fname && strlen(info.dli_fname) < size)
        strcpy(out, info.dli_fname);
}

static void load(void);
static pthread_once_t load_once = PTHREAD_ONCE_INIT;
#define LOAD_ONCE() pthread_once(&load_once, load)

typedef pthread_once_t Once;
#define ONCE_INIT PTHREAD_ONCE_INIT
#define RUN_ONCE(flag, fn) pthread_once(&(flag), (fn))
#endif

/* ------------------------------------------------------------------ the real binary */
typedef struct {
    fmi2SetDebugLoggingTYPE *setDebugLogging;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2GetRealTYPE *getReal;
    fmi2GetIntegerTYPE *getInteger;
    fmi2GetBooleanTYPE *getBoolean;
    fmi2GetStringTYPE *getString;
    fmi2SetRealTYPE *setReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2SetStringTYPE *setString;
    fmi2GetFMUstateTYPE *getFMUstate;
    fmi2SetFMUstateTYPE *setFMUstate;
    fmi2FreeFMUstateTYPE *freeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *serializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *serializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *deSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *getDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *setRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *getRealOutputDerivatives;
    fmi2DoStepTYPE *doStep;
    fmi2CancelStepTYPE *cancelStep;
    fmi2GetStatusTYPE *getStatus;
    fmi2GetRealStatusTYPE *getRealStatus;
    fmi2GetIntegerStatusTYPE *getIntegerStatus;
    fmi2GetBooleanStatusTYPE *getBooleanStatus;
    fmi2GetStringStatusTYPE *getStringStatus;
} RealApi;

static RealApi api;
static char load_error[2048]; /* empty when loading succeeded */

static void set_error(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(load_error, sizeof load_error, fmt, ap);
    va_end(ap);
}

/* Directory of this shared object (with trailing '/'), or "" if unknown. */
static void own_directory(char *out, size_t size)
{
    char file[4096];
    char *end = NULL;
    out[0] = '\0';
    own_file(file, sizeof file);
    for (char *p = file; *p; p++)
        if (strchr(DIR_SEPARATORS, *p))
            end = p;
    if (end && (size_t)(end - file) + 1 < size) {
        size_t n = (size_t)(end - file) + 1;
        memcpy(out, file, n);
        out[n] = '\0';
    }
}

/* Start the interpreter unless the host runs one: without signal handlers (the host's
 * SIGINT stays the host's), and never finalised. pythonfmu would start it itself and
 * call Py_Finalize from its library destructor at exit, which after a slave exception
 * crashes the host in the garbage collector (heap corruption, about one exit in five). */
static int start_interpreter(void)
{
    int (*is_initialized)(void) = (int (*)(void))python_symbol("Py_IsInitialized");
    void (*initialize_ex)(int) = (void (*)(int))python_symbol("Py_InitializeEx");
    void *(*save_thread)(void) = (void *(*)(void))python_symbol("PyEval_SaveThread");

    if (!is_initialized || !initialize_ex || !save_thread) {
        set_error("libpython lacks Py_IsInitialized, Py_InitializeEx or PyEval_SaveThread");
        return 0;
    }
    if (!is_initialized()) {
        /* An absolute program name: Python derives its prefix (stdlib) from it, never from
         * a "python3" found on the host's PATH; if the file is missing the prefix compiled
         * into libpython is used. */
        void (*set_program_name)(const wchar_t *) =
            (void (*)(const wchar_t *))python_symbol("Py_SetProgramName");
        static wchar_t program[1024];
        if (set_program_name && program_name(program, 1024))
            set_program_name(program);
        initialize_ex(0);
        save_thread(); /* release the GIL: pythonfmu takes it with PyGILState_Ensure */
    }
    return 1;
}

static int load_libpython(void)
{
    const char *candidates[8];
    char tried[3000] = "";
    int n = 0;
    const char *env = getenv("CUEING_FMU_LIBPYTHON");

    if (python_symbol("Py_IsInitialized"))
        return start_interpreter(); /* a Python host, or one that has libpython global */
    if (env && *env)
        candidates[n++] = env;
    n += python_candidates(candidates + n);
    if (*SHIM_LIBPYTHON)
        candidates[n++] = SHIM_LIBPYTHON;
    if (*SHIM_LIBPYTHON_SONAME)
        candidates[n++] = SHIM_LIBPYTHON_SONAME;
    for (int i = 0; i < n; i++) {
        if (open_library(candidates[i], 1))
            return start_interpreter();
        size_t used = strlen(tried);
        snprintf(tried + used, sizeof tried - used, "%s%s (%s)", used ? "; " : "",
                 candidates[i], library_error());
    }
    set_error("cannot load libpython: tried %s. Install the Python that built this FMU "
              "(%s) or point CUEING_FMU_LIBPYTHON at a compatible libpython",
              n ? tried : "nothing", *SHIM_LIBPYTHON ? SHIM_LIBPYTHON : SHIM_LIBPYTHON_SONAME);
    return 0;
}

#define RESOLVE(field, name)                                                           \
    do {                                                                               \
        *(void **)(&api.field) = library_symbol(handle, name);                         \
        if (!api.field) {                                                              \
            set_error("%s: missing symbol %s", path, name);                            \
            return;                                                                    \
        }                                                                              \
    } while (0)

static void load(void)
{
    char path[4096];
    Library handle;

    if (!load_libpython())
        return;
    own_directory(path, sizeof path);
    if (strlen(path) + strlen(SHIM_REAL_BINARY) + 1 > sizeof path) {
        set_error("path of the FMU binary is too long");
        return;
    }
    strcat(path, SHIM_REAL_BINARY);
    handle = open_library(path, 0);
    if (!handle) {
        set_error("cannot load pythonfmu's binary: %s", library_error());
        return;
    }
    RESOLVE(setDebugLogging, "fmi2SetDebugLogging");
    RESOLVE(instantiate, "fmi2Instantiate");
    RESOLVE(freeInstance, "fmi2FreeInstance");
    RESOLVE(setupExperiment, "fmi2SetupExperiment");
    RESOLVE(enterInitializationMode, "fmi2EnterInitializationMode");
    RESOLVE(exitInitializationMode, "fmi2ExitInitializationMode");
    RESOLVE(terminate, "fmi2Terminate");
    RESOLVE(reset, "fmi2Reset");
    RESOLVE(getReal, "fmi2GetReal");
    RESOLVE(getInteger, "fmi2GetInteger");
    RESOLVE(getBoolean, "fmi2GetBoolean");
    RESOLVE(getString, "fmi2GetString");
    RESOLVE(setReal, "fmi2SetReal");
    RESOLVE(setInteger, "fmi2SetInteger");
    RESOLVE(setBoolean, "fmi2SetBoolean");
    RESOLVE(setString, "fmi2SetString");
    RESOLVE(getFMUstate, "fmi2GetFMUstate");
    RESOLVE(setFMUstate, "fmi2SetFMUstate");
    RESOLVE(freeFMUstate, "fmi2FreeFMUstate");
    RESOLVE(serializedFMUstateSize, "fmi2SerializedFMUstateSize");
    RESOLVE(serializeFMUstate, "fmi2SerializeFMUstate");
    RESOLVE(deSerializeFMUstate, "fmi2DeSerializeFMUstate");
    RESOLVE(getDirectionalDerivative, "fmi2GetDirectionalDerivative");
    RESOLVE(setRealInputDerivatives, "fmi2SetRealInputDerivatives");
    RESOLVE(getRealOutputDerivatives, "fmi2GetRealOutputDerivatives");
    RESOLVE(doStep, "fmi2DoStep");
    RESOLVE(cancelStep, "fmi2CancelStep");
    RESOLVE(getStatus, "fmi2GetStatus");
    RESOLVE(getRealStatus, "fmi2GetRealStatus");
    RESOLVE(getIntegerStatus, "fmi2GetIntegerStatus");
    RESOLVE(getBooleanStatus, "fmi2GetBooleanStatus");
    RESOLVE(getStringStatus, "fmi2GetStringStatus");
    load_error[0] = '\0';
}

/* ------------------------------------------------------------------ instances */
typedef struct {
    fmi2Status status;
    char *category;
    char *text;
} Message;

/* Direct value access: per value reference, where the value lives (NULL: not served here). */
typedef struct {
    fmi2ValueReference n;           /* table size: max value reference + 1 (0: off) */
    double **real_get;              /* Real outputs and inputs */
    double **real_set;              /* Real inputs */
    int **int_get;                  /* Integer outputs (int32) */
    int **bool_get;                 /* Boolean outputs (int32 0/1) */
    void *keep;                     /* PyObject*: the arrays holding them (a reference) */
    int (*step)(const uint64_t *, double); /* the direct doStep (NULL: none) */
    const uint64_t *step_ctx;       /* its context (an array among keep) */
} Fast;

typedef struct {
    fmi2Component real;             /* pythonfmu's instance */
    fmi2CallbackFunctions host;     /* the host's callbacks (copy) */
    fmi2CallbackFunctions mine;     /* what pythonfmu gets: our logger, host's memory */
    char *instance_name;
    int parameter_error;            /* marker categories logged during the current call */
    int warning;
    fmi2Boolean logging_on;         /* the host's logging setting */
    size_t n_categories;            /* the host's categories (0: all) */
    char **categories;
    Message *messages;              /* buffered during the current call */
    size_t n_messages, cap_messages;
    Fast fast;
    int fast_off;                   /* CUEING_FMU_FAST_IO=0 at instantiation */
} Shim;

static char *copy_text(const char *text)
{
    size_t n = strlen(text ? text : "") + 1;
    char *out = (char *)malloc(n);
    if (out)
        memcpy(out, text ? text : "", n);
    return out;
}

/* pythonfmu's logger calls arrive here: format once, note the markers, buffer. */
static void shim_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    Shim *s = (Shim *)env;
    char text[8192];
    va_list ap;
    (void)instance;

    if (category && (strcmp(category, SHIM_PARAMETER_CATEGORY) == 0 ||
                     strcmp(category, SHIM_STATE_CATEGORY) == 0))
        s->parameter_error = 1;
    else if (category && strcmp(category, SHIM_WARNING_CATEGORY) == 0)
        s->warning = 1;
    else if (status == fmi2Fatal && s->parameter_error)
        return; /* pythonfmu's report of the parameter error the slave already named */
    va_start(ap, message);
    vsnprintf(text, sizeof text, message ? message : "", ap);
    va_end(ap);
    if (s->n_messages == s->cap_messages) {
        size_t cap = s->cap_messages ? 2 * s->cap_messages : 8;
        Message *grown = (Message *)realloc(s->messages, cap * sizeof *grown);
        if (!grown)
            return;
        s->messages = grown;
        s->cap_messages = cap;
    }
    s->messages[s->n_messages].status = status;
    s->messages[s->n_messages].category = copy_text(category);
    s->messages[s->n_messages].text = copy_text(text);
    s->n_messages++;
}

static int category_enabled(const Shim *s, const char *category)
{
    if (!s->logging_on)
        return 0;
    if (s->n_categories == 0)
        return 1;
    for (size_t i = 0; i < s->n_categories; i++)
        if (strcmp(s->categories[i], category) == 0 || strcmp(s->categories[i], "logAll") == 0)
            return 1;
    return 0;
}

/* Pass the buffered messages to the host (no Python frame of ours is active now). */
static void flush_messages(Shim *s, fmi2String instance)
{
    char escaped[16384];
    for (size_t m = 0; m < s->n_messages; m++) {
        Message *msg = &s->messages[m];
        if (s->host.logger && msg->text && msg->category &&
            (msg->status != fmi2OK || category_enabled(s, msg->category))) {
            size_t j = 0;
            /* The host's logger treats the message as a printf format: escape '%'. */
            for (size_t i = 0; msg->text[i] && j + 2 < sizeof escaped; i++) {
                if (msg->text[i] == '%')
                    escaped[j++] = '%';
                escaped[j++] = msg->text[i];
            }
            escaped[j] = '\0';
            s->host.logger(s->host.componentEnvironment, instance, msg->status, msg->category,
                           escaped);
        }
        free(msg->category);
        free(msg->text);
    }
    s->n_messages = 0;
}

static fmi2Status mapped(Shim *s, fmi2Status status)
{
    int parameter_error = s->parameter_error, warning = s->warning;
    s->parameter_error = 0;
    s->warning = 0;
    flush_messages(s, s->instance_name);
    if (status == fmi2Fatal && parameter_error)
        return fmi2Error;
    if (status == fmi2OK && warning)
        return fmi2Warning;
    return status;
}

static void free_categories(Shim *s)
{
    for (size_t i = 0; i < s->n_categories; i++)
        free(s->categories[i]);
    free(s->categories);
    s->categories = NULL;
    s->n_categories = 0;
}


/* ------------------------------------------------------------------ direct value access */
/* The few Python C API functions used, resolved from the global scope (no Python.h: the
 * shim is built without Python headers; every object is a void*). */
typedef struct {
    int ok;
    int (*gil_ensure)(void);
    void (*gil_release)(int);
    void *(*import_module)(const char *);
    void *(*get_attr)(void *, const char *);
    void *(*dict_get)(void *, void *);           /* borrowed */
    int (*dict_del)(void *, void *);
    void *(*long_from_ulong)(unsigned long);
    unsigned long (*thread_ident)(void);
    void *(*call_no_args)(void *);
    void *(*tuple_get)(void *, ptrdiff_t);       /* borrowed; Py_ssize_t */
    int (*bytes_as)(void *, char **, ptrdiff_t *); /* Py_ssize_t */
    void (*incref)(void *);
    void (*decref)(void *);
    void (*err_clear)(void);
    int (*is_initialized)(void);
} PyApi;

static PyApi py;
static Once py_once = ONCE_INIT;

#define PY_RESOLVE(field, name)                                                        \
    do {                                                                               \
        *(void **)(&py.field) = python_symbol(name);                                   \
        if (!py.field)                                                                 \
            return;                                                                    \
    } while (0)

static void resolve_python(void)
{
    PY_RESOLVE(gil_ensure, "PyGILState_Ensure");
    PY_RESOLVE(gil_release, "PyGILState_Release");
    PY_RESOLVE(import_module, "PyImport_ImportModule");
    PY_RESOLVE(get_attr, "PyObject_GetAttrString");
    PY_RESOLVE(dict_get, "PyDict_GetItem");
    PY_RESOLVE(dict_del, "PyDict_DelItem");
    PY_RESOLVE(long_from_ulong, "PyLong_FromUnsignedLong");
    PY_RESOLVE(thread_ident, "PyThread_get_thread_ident");
    PY_RESOLVE(call_no_args, "PyObject_CallNoArgs");
    PY_RESOLVE(tuple_get, "PyTuple_GetItem");
    PY_RESOLVE(bytes_as, "PyBytes_AsStringAndSize");
    PY_RESOLVE(incref, "Py_IncRef");
    PY_RESOLVE(decref, "Py_DecRef");
    PY_RESOLVE(err_clear, "PyErr_Clear");
    PY_RESOLVE(is_initialized, "Py_IsInitialized");
    py.ok = 1;
}

static void fast_free_tables(Fast *f)
{
    free(f->real_get);
    free(f->real_set);
    free(f->int_get);
    free(f->bool_get);
    memset(f, 0, sizeof *f);
}

/* Drop the table and the reference to the arrays (before pythonfmu frees or replaces the
 * instance). */
static void fast_drop(Shim *s)
{
    void *keep = s->fast.keep;
    fast_free_tables(&s->fast);
    if (keep && py.ok && py.is_initialized()) {
        int gil = py.gil_ensure();
        py.decref(keep);
        py.gil_release(gil);
    }
}

static uint32_t le32(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static uint64_t le64(const unsigned char *p)
{
    return (uint64_t)le32(p) | (uint64_t)le32(p + 4) << 32;
}

/* Build the table from the table bytes of CueingSlave._fmi2_fast_table (see there). */
static int fast_parse(Fast *f, const unsigned char *data, ptrdiff_t size)
{
    uint32_t count, max_vr = 0;
    if (size < 4)
        return 0;
    count = le32(data);
    if ((ptrdiff_t)4 + 16 * (ptrdiff_t)count != size || count == 0)
        return 0;
    for (uint32_t i = 0; i < count; i++) {
        uint32_t vr = le32(data + 4 + 16 * i);
        if (vr > max_vr)
            max_vr = vr;
    }
    if (max_vr >= 1u << 20)
        return 0;
    f->n = max_vr + 1;
    f->real_get = (double **)calloc(f->n, sizeof(double *));
    f->real_set = (double **)calloc(f->n, sizeof(double *));
    f->int_get = (int **)calloc(f->n, sizeof(int *));
    f->bool_get = (int **)calloc(f->n, sizeof(int *));
    if (!f->real_get || !f->real_set || !f->int_get || !f->bool_get)
        return 0;
    for (uint32_t i = 0; i < count; i++) {
        const unsigned char *row = data + 4 + 16 * i;
        uint32_t vr = le32(row), kind = le32(row + 4);
        void *address = (void *)(uintptr_t)le64(row + 8);
        switch (kind) {
        case 1: f->real_get[vr] = (double *)address; break;
        case 2: f->real_get[vr] = f->real_set[vr] = (double *)address; break;
        case 3: f->int_get[vr] = (int *)address; break;
        case 4: f->bool_get[vr] = (int *)address; break;
        default: return 0;
        }
    }
    return 1;
}

/* After pythonfmu made a Python instance in this thread: take it from the registry
 * (fmu_common.FAST_IO_REGISTRY) and its table. Any failure leaves the fast path off for
 * this instance (every call then goes through pythonfmu). */
static void fast_attach(Shim *s)
{
    void *sys, *registry, *key, *ref, *slave = NULL, *method = NULL, *result = NULL;
    int gil;

    RUN_ONCE(py_once, resolve_python);
    if (!py.ok || !py.is_initialized())
        return;
    gil = py.gil_ensure();
    sys = py.import_module("sys");
    registry = sys ? py.get_attr(sys, "_cueing_fmi2_fast_io") : NULL;
    key = py.long_from_ulong(py.thread_ident());
    ref = registry && key ? py.dict_get(registry, key) : NULL;
    if (ref)
        slave = py.call_no_args(ref); /* the weak reference's object, or None */
    if (registry && key && ref)
        py.dict_del(registry, key);  /* taken: never offered twice */
    if (slave && !s->fast_off)
        method = py.get_attr(slave, "_fmi2_fast_table");
    if (method)
        result = py.call_no_args(method);
    if (result) {
        void *table = py.tuple_get(result, 0), *keep = py.tuple_get(result, 1);
        char *data = NULL;
        ptrdiff_t size = 0;
        if (table && keep && py.bytes_as(table, &data, &size) == 0 &&
            fast_parse(&s->fast, (const unsigned char *)data, size)) {
            void *step = py.tuple_get(result, 2); /* NULL (IndexError) if no third item */
            py.incref(keep);
            s->fast.keep = keep;
            if (step && py.bytes_as(step, &data, &size) == 0 && size == 16) {
                const unsigned char *p = (const unsigned char *)data;
                *(void **)(&s->fast.step) = (void *)(uintptr_t)le64(p);
                s->fast.step_ctx = (const uint64_t *)(uintptr_t)le64(p + 8);
                if (!s->fast.step || !s->fast.step_ctx)
                    s->fast.step = NULL;
            }
        } else {
            fast_free_tables(&s->fast);
        }
    }
    py.err_clear(); /* a failure here is no error of the FMU: the slow path serves */
    if (result) py.decref(result);
    if (method) py.decref(method);
    if (slave) py.decref(slave);
    if (key) py.decref(key);
    if (registry) py.decref(registry);
    if (sys) py.decref(sys);
    py.gil_release(gil);
}

#define FAST_GET(fname, field, type)                                                   \
    static int fname(const Fast *f, const fmi2ValueReference vr[], size_t nvr, type v[]) \
    {                                                                                  \
        if (!f->n || (nvr && !vr))                                                     \
            return 0;                                                                  \
        for (size_t i = 0; i < nvr; i++) {                                             \
            if (vr[i] >= f->n || !f->field[vr[i]])                                     \
                return 0;                                                              \
            v[i] = *f->field[vr[i]];                                                   \
        }                                                                              \
        return 1;                                                                      \
    }

FAST_GET(fast_get_real, real_get, fmi2Real)
FAST_GET(fast_get_integer, int_get, fmi2Integer)
FAST_GET(fast_get_boolean, bool_get, fmi2Boolean)

static int fast_set_real(const Fast *f, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2Real v[])
{
    if (!f->n || (nvr && (!vr || !v)))
        return 0;
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] >= f->n || !f->real_set[vr[i]])
            return 0;
    for (size_t i = 0; i < nvr; i++)
        *f->real_set[vr[i]] = v[i];
    return 1;
}

#define SHIM(c) ((Shim *)(c))
#define BEGIN(c) (SHIM(c)->parameter_error = 0, SHIM(c)->warning = 0)

/* ------------------------------------------------------------------ FMI 2 functions */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Shim *s;

    LOAD_ONCE();
    if (!functions)
        return NULL;
    if (load_error[0] || !api.instantiate) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal,
                              "logStatusFatal", "%s", load_error[0] ? load_error : "not loaded");
        return NULL;
    }
    s = (Shim *)calloc(1, sizeof *s);
    if (!s)
        return NULL;
    s->host = *functions;
    s->mine = *functions;
    s->mine.logger = shim_logger;
    s->mine.componentEnvironment = s;
    s->instance_name = copy_text(instanceName);
    s->logging_on = loggingOn;
    /* pythonfmu always logs: the host's setting is applied in flush_messages */
    s->real = api.instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &s->mine,
                              visible, fmi2True);
    flush_messages(s, s->instance_name);
    if (!s->real) {
        free(s->messages);
        free(s->instance_name);
        free(s);
        return NULL;
    }
    {
        const char *env = getenv("CUEING_FMU_FAST_IO");
        s->fast_off = env && strcmp(env, "0") == 0;
    }
    fast_attach(s);
    return s;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (!c)
        return;
    fast_drop(SHIM(c));
    api.freeInstance(SHIM(c)->real);
    flush_messages(SHIM(c), SHIM(c)->instance_name);
    free_categories(SHIM(c));
    free(SHIM(c)->messages);
    free(SHIM(c)->instance_name);
    free(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Shim *s = SHIM(c);
    BEGIN(c);
    /* Kept here, not passed on: pythonfmu must go on logging the marker categories. */
    free_categories(s);
    s->logging_on = loggingOn;
    if (loggingOn && nCategories > 0 && categories) {
        s->categories = (char **)calloc(nCategories, sizeof *s->categories);
        if (!s->categories)
            return fmi2Error;
        for (size_t i = 0; i < nCategories; i++) {
            s->categories[i] = copy_text(categories[i]);
            if (!s->categories[i]) {
                s->n_categories = i;
                free_categories(s);
                return fmi2Error;
            }
        }
        s->n_categories = nCategories;
    }
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    BEGIN(c);
    return mapped(SHIM(c), api.setupExperiment(SHIM(c)->real, toleranceDefined, tolerance,
                                               startTime, stopTimeDefined, stopTime));
}

#define FORWARD0(name, field)                                                          \
    fmi2Status name(fmi2Component c)                                                   \
    {                                                                                  \
        BEGIN(c);                                                                      \
        return mapped(SHIM(c), api.field(SHIM(c)->real));                              \
    }

FORWARD0(fmi2EnterInitializationMode, enterInitializationMode)
FORWARD0(fmi2ExitInitializationMode, exitInitializationMode)
FORWARD0(fmi2Terminate, terminate)
FORWARD0(fmi2CancelStep, cancelStep)

/* pythonfmu's reset makes a new Python instance: the table is taken anew from it. */
fmi2Status fmi2Reset(fmi2Component c)
{
    fmi2Status status;
    BEGIN(c);
    fast_drop(SHIM(c));
    status = mapped(SHIM(c), api.reset(SHIM(c)->real));
    fast_attach(SHIM(c));
    return status;
}

#define FORWARD_VALUES(name, field, type)                                              \
    fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, type value[]) \
    {                                                                                  \
        BEGIN(c);                                                                      \
        return mapped(SHIM(c), api.field(SHIM(c)->real, vr, nvr, value));              \
    }

/* Served from memory when every value reference is in the table (see "Direct value
 * access"), else by pythonfmu. */
#define FAST_VALUES(name, field, type, serve)                                          \
    fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, type value[]) \
    {                                                                                  \
        if (serve(&SHIM(c)->fast, vr, nvr, value))                                     \
            return fmi2OK;                                                             \
        BEGIN(c);                                                                      \
        return mapped(SHIM(c), api.field(SHIM(c)->real, vr, nvr, value));              \
    }

FAST_VALUES(fmi2GetReal, getReal, fmi2Real, fast_get_real)
FAST_VALUES(fmi2GetInteger, getInteger, fmi2Integer, fast_get_integer)
FAST_VALUES(fmi2GetBoolean, getBoolean, fmi2Boolean, fast_get_boolean)
FAST_VALUES(fmi2SetReal, setReal, const fmi2Real, fast_set_real)
FORWARD_VALUES(fmi2GetString, getString, fmi2String)
FORWARD_VALUES(fmi2SetInteger, setInteger, const fmi2Integer)
FORWARD_VALUES(fmi2SetBoolean, setBoolean, const fmi2Boolean)
FORWARD_VALUES(fmi2SetString, setString, const fmi2String)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    BEGIN(c);
    return mapped(SHIM(c), api.getFMUstate(SHIM(c)->real, state));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    BEGIN(c);
    return mapped(SHIM(c), api.setFMUstate(SHIM(c)->real, state));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    BEGIN(c);
    return mapped(SHIM(c), api.freeFMUstate(SHIM(c)->real, state));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    BEGIN(c);
    return mapped(SHIM(c), api.serializedFMUstateSize(SHIM(c)->real, state, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size)
{
    BEGIN(c);
    return mapped(SHIM(c), api.serializeFMUstate(SHIM(c)->real, state, bytes, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state)
{
    BEGIN(c);
    return mapped(SHIM(c), api.deSerializeFMUstate(SHIM(c)->real, bytes, size, state));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    BEGIN(c);
    return mapped(SHIM(c), api.getDirectionalDerivative(SHIM(c)->real, vUnknown, nUnknown,
                                                        vKnown, nKnown, dvKnown, dvUnknown));
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    BEGIN(c);
    return mapped(SHIM(c), api.setRealInputDerivatives(SHIM(c)->real, vr, nvr, order, value));
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    BEGIN(c);
    return mapped(SHIM(c), api.getRealOutputDerivatives(SHIM(c)->real, vr, nvr, order, value));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    const Fast *f = &SHIM(c)->fast;
    if (f->step && f->step(f->step_ctx, communicationStepSize) == 0)
        return fmi2OK; /* the direct doStep (see there) */
    BEGIN(c);
    return mapped(SHIM(c), api.doStep(SHIM(c)->real, currentCommunicationPoint,
                                      communicationStepSize, noSetFMUStatePriorToCurrentPoint));
}

#define FORWARD_STATUS(name, field, type)                                              \
    fmi2Status name(fmi2Component c, const fmi2StatusKind s, type *value)              \
    {                                                                                  \
        BEGIN(c);                                                                      \
        return mapped(SHIM(c), api.field(SHIM(c)->real, s, value));                    \
    }

FORWARD_STATUS(fmi2GetStatus, getStatus, fmi2Status)
FORWARD_STATUS(fmi2GetRealStatus, getRealStatus, fmi2Real)
FORWARD_STATUS(fmi2GetIntegerStatus, getIntegerStatus, fmi2Integer)
FORWARD_STATUS(fmi2GetBooleanStatus, getBooleanStatus, fmi2Boolean)
FORWARD_STATUS(fmi2GetStringStatus, getStringStatus, fmi2String)
