/*
 * A minimal FMI 2.0 co-simulation master in plain C: the proof that our FMUs run in a
 * non-Python host. It knows nothing of Python: it dlopen()s each FMU's
 * binaries/linux64/<modelIdentifier>.so and drives the FMI 2 calling sequence.
 *
 *   fmi2_host DESCRIPTION RESULT.csv
 *
 * DESCRIPTION is a text file, one record per line (fields separated by one space; a
 * string value is the rest of its line):
 *
 *   time START STEP N_STEPS          communication points t_k = START + k * STEP
 *   fmu NAME UNZIPDIR MODEL_ID GUID   one per FMU, in stepping (Gauss-Seidel) order
 *   param NAME R|I|B|S VR VALUE       parameter set after instantiation
 *   input NAME VR SLOT                Real input of NAME fed from row[SLOT]
 *   output NAME R|I|B VR SLOT         output of NAME written to row[SLOT] after each call
 *   column SLOT LABEL                 CSV column (slot 0 is time)
 *   force NAME VR FROM TO VALUE       Real input VR of NAME set to VALUE (strtod: "nan"
 *                                     works) before doStep k for FROM <= k < TO, after
 *                                     the connected inputs (a fault burst)
 *
 * The environment variable FMI2_HOST_LOGGING=0 instantiates with loggingOn = fmi2False
 * (the default of most hosts); otherwise logging is on.
 *
 * Semantics are those of cueing/cosim.py: instantiate, set parameters, setup experiment,
 * enter initialisation for every FMU; then in order set inputs, exit initialisation and
 * read outputs; for every step k and every FMU in order: set inputs from the current row
 * (outputs already computed for this step upstream), doStep(t_k, STEP), read outputs.
 * Rows are written with %.17g (exact round trip of doubles). Any status above
 * fmi2Warning stops the run: exit code 2 and a line "FAILED <fmu> <call> status=<s>";
 * an fmi2Warning is reported as "WARNING <fmu> <call> t=<t>" and the run goes on.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_FMUS 16
#define MAX_ITEMS 4096
#define MAX_SLOTS 4096

typedef struct {
    char name[128];
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *setReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2SetStringTYPE *setString;
    fmi2GetRealTYPE *getReal;
    fmi2GetIntegerTYPE *getInteger;
    fmi2GetBooleanTYPE *getBoolean;
    fmi2DoStepTYPE *doStep;
    char unzipdir[2048], model[128], guid[256];
} Fmu;

typedef struct {
    int fmu;
    char kind; /* R I B S */
    fmi2ValueReference vr;
    int slot;
    char value[1024];
} Item;

static Fmu fmus[MAX_FMUS];
static int n_fmus;
static Item params[MAX_ITEMS], inputs[MAX_ITEMS], outputs[MAX_ITEMS], forces[MAX_ITEMS];
static int n_params, n_inputs, n_outputs, n_forces;
static long force_from[MAX_ITEMS], force_to[MAX_ITEMS];
static char *labels[MAX_SLOTS];
static int n_slots;
static double row[MAX_SLOTS];
static int instantiated[MAX_FMUS];

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s] status=%d %s: ", instance ? instance : "?", (int)status,
            category ? category : "");
    va_start(ap, message);
    vfprintf(stderr, message ? message : "", ap);
    va_end(ap);
    fputc('\n', stderr);
}

static void free_all(void)
{
    for (int i = n_fmus - 1; i >= 0; i--)
        if (instantiated[i]) {
            fmus[i].freeInstance(fmus[i].c);
            instantiated[i] = 0;
        }
    /* no dlclose: pythonfmu's binaries must stay loaded until the process exits */
}

static double current_time;

static void check(fmi2Status s, int i, const char *call)
{
    if (s == fmi2Warning)
        fprintf(stderr, "WARNING %s %s t=%.17g\n", fmus[i].name, call, current_time);
    if (s > fmi2Warning) {
        fprintf(stderr, "FAILED %s %s status=%d\n", fmus[i].name, call, (int)s);
        free_all();
        exit(2);
    }
}

static void die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    exit(1);
}

static int find_fmu(const char *name)
{
    for (int i = 0; i < n_fmus; i++)
        if (strcmp(fmus[i].name, name) == 0)
            return i;
    die("unknown FMU %s", name);
    return -1;
}

static void *sym(void *h, const char *path, const char *name)
{
    void *p = dlsym(h, name);
    if (!p)
        die("%s: missing %s", path, name);
    return p;
}

static void load(Fmu *f)
{
    char path[4096];
    void *h;
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", f->unzipdir, f->model);
    h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h)
        die("cannot load %s: %s", path, dlerror());
    *(void **)&f->instantiate = sym(h, path, "fmi2Instantiate");
    *(void **)&f->freeInstance = sym(h, path, "fmi2FreeInstance");
    *(void **)&f->setupExperiment = sym(h, path, "fmi2SetupExperiment");
    *(void **)&f->enterInitializationMode = sym(h, path, "fmi2EnterInitializationMode");
    *(void **)&f->exitInitializationMode = sym(h, path, "fmi2ExitInitializationMode");
    *(void **)&f->terminate = sym(h, path, "fmi2Terminate");
    *(void **)&f->setReal = sym(h, path, "fmi2SetReal");
    *(void **)&f->setInteger = sym(h, path, "fmi2SetInteger");
    *(void **)&f->setBoolean = sym(h, path, "fmi2SetBoolean");
    *(void **)&f->setString = sym(h, path, "fmi2SetString");
    *(void **)&f->getReal = sym(h, path, "fmi2GetReal");
    *(void **)&f->getInteger = sym(h, path, "fmi2GetInteger");
    *(void **)&f->getBoolean = sym(h, path, "fmi2GetBoolean");
    *(void **)&f->doStep = sym(h, path, "fmi2DoStep");
}

static void set_inputs(int i)
{
    for (int k = 0; k < n_inputs; k++)
        if (inputs[k].fmu == i) {
            fmi2Real v = row[inputs[k].slot];
            check(fmus[i].setReal(fmus[i].c, &inputs[k].vr, 1, &v), i, "fmi2SetReal");
        }
}

static void get_outputs(int i)
{
    for (int k = 0; k < n_outputs; k++)
        if (outputs[k].fmu == i) {
            const Item *o = &outputs[k];
            if (o->kind == 'R') {
                fmi2Real v;
                check(fmus[i].getReal(fmus[i].c, &o->vr, 1, &v), i, "fmi2GetReal");
                row[o->slot] = v;
            } else if (o->kind == 'I') {
                fmi2Integer v;
                check(fmus[i].getInteger(fmus[i].c, &o->vr, 1, &v), i, "fmi2GetInteger");
                row[o->slot] = v;
            } else {
                fmi2Boolean v;
                check(fmus[i].getBoolean(fmus[i].c, &o->vr, 1, &v), i, "fmi2GetBoolean");
                row[o->slot] = v ? 1.0 : 0.0;
            }
        }
}

static void set_parameter(const Item *p)
{
    Fmu *f = &fmus[p->fmu];
    fmi2Status s;
    if (p->kind == 'R') {
        fmi2Real v = strtod(p->value, NULL);
        s = f->setReal(f->c, &p->vr, 1, &v);
    } else if (p->kind == 'I') {
        fmi2Integer v = (fmi2Integer)strtol(p->value, NULL, 10);
        s = f->setInteger(f->c, &p->vr, 1, &v);
    } else if (p->kind == 'B') {
        fmi2Boolean v = strcmp(p->value, "1") == 0 || strcmp(p->value, "true") == 0;
        s = f->setBoolean(f->c, &p->vr, 1, &v);
    } else {
        fmi2String v = p->value;
        s = f->setString(f->c, &p->vr, 1, &v);
    }
    check(s, p->fmu, "set parameter");
}

static void write_row(FILE *out)
{
    for (int k = 0; k < n_slots; k++)
        fprintf(out, k ? ",%.17g" : "%.17g", row[k]);
    fputc('\n', out);
}

int main(int argc, char **argv)
{
    FILE *in, *out;
    char line[4096];
    double start = 0.0, step = 0.0;
    long n_steps = 0;
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    const char *logging = getenv("FMI2_HOST_LOGGING");
    fmi2Boolean logging_on = (logging && strcmp(logging, "0") == 0) ? fmi2False : fmi2True;

    if (argc != 3)
        die("usage: %s DESCRIPTION RESULT.csv", argv[0]);
    in = fopen(argv[1], "r");
    if (!in)
        die("cannot open %s", argv[1]);
    while (fgets(line, sizeof line, in)) {
        char a[128], b[2048], c[128], d[256];
        int slot, off = 0;
        unsigned vr;
        line[strcspn(line, "\n")] = '\0';
        if (sscanf(line, "time %lf %lf %ld", &start, &step, &n_steps) == 3)
            continue;
        if (sscanf(line, "fmu %127s %2047s %127s %255s", a, b, c, d) == 4) {
            if (n_fmus == MAX_FMUS)
                die("too many FMUs");
            Fmu *f = &fmus[n_fmus++];
            strcpy(f->name, a);
            strcpy(f->unzipdir, b);
            strcpy(f->model, c);
            strcpy(f->guid, d);
            continue;
        }
        if (sscanf(line, "param %127s %1s %u %n", a, c, &vr, &off) == 3 && off > 0) {
            Item *p = &params[n_params++];
            p->fmu = find_fmu(a);
            p->kind = c[0];
            p->vr = vr;
            snprintf(p->value, sizeof p->value, "%s", line + off);
            continue;
        }
        if (sscanf(line, "input %127s %u %d", a, &vr, &slot) == 3) {
            Item *p = &inputs[n_inputs++];
            p->fmu = find_fmu(a);
            p->vr = vr;
            p->slot = slot;
            continue;
        }
        if (sscanf(line, "output %127s %1s %u %d", a, c, &vr, &slot) == 4) {
            Item *p = &outputs[n_outputs++];
            p->fmu = find_fmu(a);
            p->kind = c[0];
            p->vr = vr;
            p->slot = slot;
            continue;
        }
        if (sscanf(line, "force %127s %u %ld %ld %n", a, &vr, &force_from[n_forces],
                   &force_to[n_forces], &off) == 4 && off > 0) {
            Item *p = &forces[n_forces++];
            p->fmu = find_fmu(a);
            p->vr = vr;
            snprintf(p->value, sizeof p->value, "%s", line + off);
            continue;
        }
        if (sscanf(line, "column %d %n", &slot, &off) == 1 && off > 0) {
            if (slot < 0 || slot >= MAX_SLOTS)
                die("bad slot %d", slot);
            labels[slot] = strdup(line + off);
            if (slot + 1 > n_slots)
                n_slots = slot + 1;
            continue;
        }
        if (line[0])
            die("cannot parse description line: %s", line);
    }
    fclose(in);
    if (n_fmus == 0 || step <= 0.0 || n_steps < 1)
        die("description lacks FMUs or a time line");
    current_time = start;

    out = fopen(argv[2], "w");
    if (!out)
        die("cannot write %s", argv[2]);
    for (int k = 0; k < n_slots; k++)
        fprintf(out, k ? ",\"%s\"" : "\"%s\"", labels[k] ? labels[k] : "");
    fputc('\n', out);

    for (int i = 0; i < n_fmus; i++) {
        char uri[4200];
        Fmu *f = &fmus[i];
        load(f);
        snprintf(uri, sizeof uri, "file://%s/resources", f->unzipdir);
        f->c = f->instantiate(f->name, fmi2CoSimulation, f->guid, uri, &callbacks, fmi2False,
                              logging_on);
        if (!f->c) {
            fprintf(stderr, "FAILED %s fmi2Instantiate status=-1\n", f->name);
            free_all();
            return 2;
        }
        instantiated[i] = 1;
        for (int k = 0; k < n_params; k++)
            if (params[k].fmu == i)
                set_parameter(&params[k]);
        check(f->setupExperiment(f->c, fmi2False, 0.0, start, fmi2False, 0.0), i,
              "fmi2SetupExperiment");
        check(f->enterInitializationMode(f->c), i, "fmi2EnterInitializationMode");
    }
    for (int i = 0; i < n_fmus; i++) {
        set_inputs(i);
        check(fmus[i].exitInitializationMode(fmus[i].c), i, "fmi2ExitInitializationMode");
        get_outputs(i);
    }
    row[0] = start;
    write_row(out);
    for (long k = 0; k < n_steps; k++) {
        double t = start + k * step;
        current_time = t;
        for (int i = 0; i < n_fmus; i++) {
            set_inputs(i);
            for (int j = 0; j < n_forces; j++)
                if (forces[j].fmu == i && force_from[j] <= k && k < force_to[j]) {
                    fmi2Real v = strtod(forces[j].value, NULL);
                    check(fmus[i].setReal(fmus[i].c, &forces[j].vr, 1, &v), i, "fmi2SetReal");
                }
            check(fmus[i].doStep(fmus[i].c, t, step, fmi2True), i, "fmi2DoStep");
            get_outputs(i);
        }
        row[0] = start + (k + 1) * step;
        write_row(out);
    }
    for (int i = 0; i < n_fmus; i++)
        check(fmus[i].terminate(fmus[i].c), i, "fmi2Terminate");
    free_all();
    fclose(out);
    return 0;
}
