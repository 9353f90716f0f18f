/* A minimal FMI 2.0 co-simulation host in C, for the tests: loads an FMU's shared
 * library, instantiates it with debug logging, sets integer parameters, runs steps
 * with a reversal of the integer input `direction` and prints real outputs.
 *
 * usage: fmi2_host LIB RESOURCE_URI GUID H NSTEPS REVERSE_AT DIR_VR OUT_VR...
 *                  [-p VR=VALUE ...]
 * prints one line per step: t followed by the outputs (%.17g), and "status N" lines
 * for non-OK steps. Exit 0 when every call returned OK. With FMI2_HOST_QUICK_EXIT set
 * it leaves through _exit() after fmi2FreeInstance, skipping the exit handlers.
 * It needs no environment variables: the FMU's Linux binary loads the Python it was
 * built with (docs/fmu.md, C and C++ hosts). */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status;
typedef struct {
    void (*logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

static void logger(void *env, const char *name, fmi2Status status, const char *category,
                   const char *message, ...) {
    (void)env; (void)category;
    fprintf(stderr, "[%s %d] ", name, status);
    va_list ap;
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

typedef fmi2Component (*Instantiate)(const char *, int, const char *, const char *,
                                     const fmi2CallbackFunctions *, int, int);
typedef fmi2Status (*SetupExperiment)(fmi2Component, int, double, double, int, double);
typedef fmi2Status (*ComponentCall)(fmi2Component);
typedef fmi2Status (*SetInteger)(fmi2Component, const fmi2ValueReference *, size_t, const int *);
typedef fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference *, size_t, double *);
typedef fmi2Status (*DoStep)(fmi2Component, double, double, int);
typedef void (*FreeInstance)(fmi2Component);

#define SYM(T, name) T name = (T)dlsym(lib, #name); \
    if (!name) { fprintf(stderr, "no %s\n", #name); return 2; }

int main(int argc, char **argv) {
    if (argc < 9) { fprintf(stderr, "usage: see source\n"); return 2; }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    const char *uri = argv[2], *guid = argv[3];
    double h = atof(argv[4]);
    int nsteps = atoi(argv[5]), reverse_at = atoi(argv[6]);
    fmi2ValueReference dir_vr = (fmi2ValueReference)atoi(argv[7]);
    fmi2ValueReference outs[32];
    int nout = 0, k = 8;
    for (; k < argc && strcmp(argv[k], "-p") != 0; k++) outs[nout++] = atoi(argv[k]);
    SYM(Instantiate, fmi2Instantiate)
    SYM(SetupExperiment, fmi2SetupExperiment)
    SYM(ComponentCall, fmi2EnterInitializationMode)
    SYM(ComponentCall, fmi2ExitInitializationMode)
    SYM(SetInteger, fmi2SetInteger)
    SYM(GetReal, fmi2GetReal)
    SYM(DoStep, fmi2DoStep)
    SYM(ComponentCall, fmi2Terminate)
    SYM(FreeInstance, fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("c-host", 1, guid, uri, &cb, 0, 1);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 1; }
    int bad = 0;
    bad |= fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0);
    bad |= fmi2EnterInitializationMode(c);
    for (k = k + 1; k < argc; k++) {
        fmi2ValueReference vr = (fmi2ValueReference)atoi(argv[k]);
        int value = atoi(strchr(argv[k], '=') + 1);
        bad |= fmi2SetInteger(c, &vr, 1, &value);
    }
    bad |= fmi2ExitInitializationMode(c);
    double t = 0.0, y[32];
    for (int i = 0; i < nsteps; i++) {
        int d = i < reverse_at ? 1 : -1;
        bad |= fmi2SetInteger(c, &dir_vr, 1, &d);
        fmi2Status s = fmi2DoStep(c, t, h, 1);
        if (s != 0) { printf("status %d\n", s); bad = 1; }
        t += h;
        bad |= fmi2GetReal(c, outs, nout, y);
        printf("%.17g", t);
        for (int j = 0; j < nout; j++) printf(" %.17g", y[j]);
        printf("\n");
    }
    bad |= fmi2Terminate(c);
    fmi2FreeInstance(c);
    if (getenv("FMI2_HOST_QUICK_EXIT")) {
        /* skip the exit handlers: docs/fmu.md, known host issues (scipy's libgfortran) */
        fflush(stdout);
        fflush(stderr);
        _exit(bad ? 1 : 0);
    }
    return bad ? 1 : 0;
}
