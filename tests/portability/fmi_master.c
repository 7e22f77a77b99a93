/* A small FMI 2.0 Co-Simulation master in C for the portability checks
 * (tests/test_portability.py): the plant FMU in closed loop with the estimator FMU, in exactly
 * the order of the Python harness tests/cosim.py, on any platform that has a C compiler.
 * Built natively with gcc (dlopen, binaries/linux64/ID.so) and with x86_64-w64-mingw32-gcc
 * (LoadLibrary, binaries/win64/ID.dll, run under wine), against fmpy's copy of the official
 * FMI 2.0 headers.
 *
 *   fmi_master PLANT_DIR ESTIMATOR_DIR PROFILE_CSV OUT_CSV [PLANT_LIB ESTIMATOR_LIB]
 *   fmi_master --replay ESTIMATOR_DIR RECORDING_CSV OUT_CSV [ESTIMATOR_LIB]
 *
 * PLANT_DIR and ESTIMATOR_DIR are extracted FMUs: the GUID, the model identifier and the
 * value references are read from their modelDescription.xml (by variable name), the library
 * is DIR/binaries/<platform>/<modelIdentifier>.<so|dll> unless PLANT_LIB/ESTIMATOR_LIB are
 * given, and the resource location is the file: URI of DIR/resources. PROFILE_CSV is the
 * demand as `virtual-bench profile NAME` prints it (header time,force_demand; time = k*h exactly).
 *
 * Every communication step, h = 0.2 ms, t = k*h:
 *     plant force_demand := demand[k]; read the plant outputs;
 *     estimator motor_angle, motor_current_q := plant outputs; estimator doStep(t, h);
 *     read the estimator outputs; record the row for t; plant doStep(t, h)
 * The first run is written to OUT_CSV (the columns of cosim.COLUMNS, floats with %.17g, the
 * status as an integer). Then, each compared bit for bit with the first run:
 *   - both FMU states as saved with fmi2GetFMUstate at k = n/2, set back with fmi2SetFMUstate,
 *     and steps n/2..n-1 again;
 *   - the same states serialized (fmi2SerializedFMUstateSize, fmi2SerializeFMUstate) at
 *     k = n/2, deserialized (fmi2DeSerializeFMUstate) and set, and steps n/2..n-1 again;
 *   - fmi2Reset of both, initialization, and the whole run again.
 * --replay runs the estimator alone on the plant outputs of a recording (such as OUT_CSV of
 * another platform), in the same order, and writes the recording again with the estimator's
 * columns replaced: byte-identical to RECORDING_CSV when the estimator computes bit for bit
 * what it computed there (strtod and %.17g round-trip every double exactly).
 * Prints a few "key value" lines; exit status 0 when every check held, 1 when one failed,
 * 2 on bad input or a library that does not load.
 */
#ifdef _WIN32
#define WIN32_LEAN_AND_MEAN
#include <windows.h>
#define PLATFORM "win64"
#define LIBRARY_SUFFIX ".dll"
#else
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#define PLATFORM "linux64"
#define LIBRARY_SUFFIX ".so"
#endif
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define H 2e-4

static int failures = 0;

#define CHECK(call)                                                                           \
    do {                                                                                      \
        fmi2Status s_ = (call);                                                               \
        if (s_ != fmi2OK) {                                                                   \
            fprintf(stderr, "%s:%d: %s returned %d\n", __FILE__, __LINE__, #call, (int)s_);   \
            failures++;                                                                       \
        }                                                                                     \
    } while (0)

static void die(const char *what, const char *detail) {
    fprintf(stderr, "fmi_master: %s%s%s\n", what, detail ? ": " : "", detail ? detail : "");
    exit(2);
}

/* ---- modelDescription.xml: a trivial scan, no XML parser ---------------------------------- */

static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) die("cannot open", path);
    fseek(f, 0, SEEK_END);
    long size = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *text = malloc((size_t)size + 1);
    if (!text || fread(text, 1, (size_t)size, f) != (size_t)size) die("cannot read", path);
    text[size] = '\0';
    fclose(f);
    return text;
}

/* The value of attribute `name` (preceded by white space) in [begin, end); malloc'ed. */
static char *attribute(const char *begin, const char *end, const char *name) {
    size_t n = strlen(name);
    for (const char *p = begin; p && p < end; p++) {
        p = strstr(p, name);
        if (!p || p >= end) break;
        if ((p[-1] == ' ' || p[-1] == '\n' || p[-1] == '\t' || p[-1] == '\r') && p[n] == '=' && p[n + 1] == '"') {
            const char *v = p + n + 2, *q = strchr(v, '"');
            if (!q || q > end) break;
            char *out = malloc((size_t)(q - v) + 1);
            memcpy(out, v, (size_t)(q - v));
            out[q - v] = '\0';
            return out;
        }
    }
    return NULL;
}

/* The attribute of the first element `<tag ...>`. */
static char *element_attribute(const char *xml, const char *tag, const char *name) {
    const char *p = strstr(xml, tag), *end = p ? strchr(p, '>') : NULL;
    return end ? attribute(p, end, name) : NULL;
}

/* The valueReference of the ScalarVariable named `name`. */
static fmi2ValueReference value_reference(const char *xml, const char *fmu, const char *name) {
    for (const char *p = strstr(xml, "<ScalarVariable"); p; p = strstr(p + 1, "<ScalarVariable")) {
        const char *end = strchr(p, '>');
        if (!end) break;
        char *n = attribute(p, end, "name");
        int match = n && strcmp(n, name) == 0;
        free(n);
        if (match) {
            char *vr = attribute(p, end, "valueReference");
            if (!vr) break;
            fmi2ValueReference r = (fmi2ValueReference)strtoul(vr, NULL, 10);
            free(vr);
            return r;
        }
    }
    fprintf(stderr, "fmi_master: %s has no variable %s\n", fmu, name);
    exit(2);
}

/* ---- the library ---------------------------------------------------------------------------- */

typedef struct {
    const char *label;
    char *xml, *guid, *identifier, *uri;
#ifdef _WIN32
    HMODULE handle;
#else
    void *handle;
#endif
    fmi2Component c;
    fmi2CallbackFunctions callbacks; /* kept for the instance's lifetime */
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_initialization_mode;
    fmi2ExitInitializationModeTYPE *exit_initialization_mode;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2GetIntegerTYPE *get_integer;
    fmi2DoStepTYPE *do_step;
    fmi2GetFMUstateTYPE *get_fmu_state;
    fmi2SetFMUstateTYPE *set_fmu_state;
    fmi2FreeFMUstateTYPE *free_fmu_state;
    fmi2SerializedFMUstateSizeTYPE *serialized_fmu_state_size;
    fmi2SerializeFMUstateTYPE *serialize_fmu_state;
    fmi2DeSerializeFMUstateTYPE *deserialize_fmu_state;
    int resources_seen;
} Fmu;

static void *symbol(Fmu *fmu, const char *name) {
#ifdef _WIN32
    void *p = (void *)GetProcAddress(fmu->handle, name);
#else
    void *p = dlsym(fmu->handle, name);
#endif
    if (!p) die("missing symbol", name);
    return p;
}

/* Percent-encodes everything but unreserved characters, '/' and ':'. */
static void append_encoded(char *out, size_t cap, const char *path) {
    size_t n = strlen(out);
    for (const unsigned char *p = (const unsigned char *)path; *p && n + 4 < cap; p++) {
        if ((*p >= 'A' && *p <= 'Z') || (*p >= 'a' && *p <= 'z') || (*p >= '0' && *p <= '9') || strchr("-._~/:", *p))
            out[n++] = (char)*p;
        else
            n += (size_t)sprintf(out + n, "%%%02X", *p);
    }
    out[n] = '\0';
}

/* file:///abs/dir/resources (linux) or file:///Z:/abs/dir/resources (windows). */
static char *resource_uri(const char *dir) {
    char absolute[4096];
#ifdef _WIN32
    DWORD n = GetFullPathNameA(dir, sizeof absolute, absolute, NULL);
    if (n == 0 || n >= sizeof absolute) die("cannot resolve", dir);
    for (char *p = absolute; *p; p++)
        if (*p == '\\') *p = '/';
    const char *prefix = "file:///";
#else
    if (!realpath(dir, absolute)) die("cannot resolve", dir);
    const char *prefix = "file://";
#endif
    size_t cap = 3 * strlen(absolute) + 64;
    char *uri = malloc(cap);
    strcpy(uri, prefix);
    append_encoded(uri, cap, absolute);
    strcat(uri, strcmp(absolute, "/") == 0 ? "resources" : "/resources");
    return uri;
}

static void load(Fmu *fmu, const char *label, const char *dir, const char *library) {
    char path[4096];
    memset(fmu, 0, sizeof *fmu);
    fmu->label = label;
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    fmu->xml = read_file(path);
    fmu->guid = element_attribute(fmu->xml, "<fmiModelDescription", "guid");
    fmu->identifier = element_attribute(fmu->xml, "<CoSimulation", "modelIdentifier");
    if (!fmu->guid || !fmu->identifier) die("no guid or CoSimulation modelIdentifier in", path);
    fmu->uri = resource_uri(dir);
    if (!library) {
        snprintf(path, sizeof path, "%s/binaries/" PLATFORM "/%s" LIBRARY_SUFFIX, dir, fmu->identifier);
        library = path;
    }
#ifdef _WIN32
    char absolute[4096];
    DWORD n = GetFullPathNameA(library, sizeof absolute, absolute, NULL);
    if (n == 0 || n >= sizeof absolute) die("cannot resolve", library);
    /* The library's own folder is searched for the DLLs it imports, as the standard asks. */
    fmu->handle = LoadLibraryExA(absolute, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
    if (!fmu->handle) {
        char why[512];
        snprintf(why, sizeof why, "%s (error %lu)", absolute, (unsigned long)GetLastError());
        die("LoadLibrary failed", why);
    }
#else
    fmu->handle = dlopen(library, RTLD_NOW | RTLD_LOCAL);
    if (!fmu->handle) die("dlopen failed", dlerror());
#endif
    fmu->instantiate = symbol(fmu, "fmi2Instantiate");
    fmu->free_instance = symbol(fmu, "fmi2FreeInstance");
    fmu->setup_experiment = symbol(fmu, "fmi2SetupExperiment");
    fmu->enter_initialization_mode = symbol(fmu, "fmi2EnterInitializationMode");
    fmu->exit_initialization_mode = symbol(fmu, "fmi2ExitInitializationMode");
    fmu->terminate = symbol(fmu, "fmi2Terminate");
    fmu->reset = symbol(fmu, "fmi2Reset");
    fmu->set_real = symbol(fmu, "fmi2SetReal");
    fmu->get_real = symbol(fmu, "fmi2GetReal");
    fmu->get_integer = symbol(fmu, "fmi2GetInteger");
    fmu->do_step = symbol(fmu, "fmi2DoStep");
    fmu->get_fmu_state = symbol(fmu, "fmi2GetFMUstate");
    fmu->set_fmu_state = symbol(fmu, "fmi2SetFMUstate");
    fmu->free_fmu_state = symbol(fmu, "fmi2FreeFMUstate");
    fmu->serialized_fmu_state_size = symbol(fmu, "fmi2SerializedFMUstateSize");
    fmu->serialize_fmu_state = symbol(fmu, "fmi2SerializeFMUstate");
    fmu->deserialize_fmu_state = symbol(fmu, "fmi2DeSerializeFMUstate");
    printf("%s_library %s\n%s_resource_uri %s\n", label, library, label, fmu->uri);
}

static void unload(Fmu *fmu) {
#ifdef _WIN32
    FreeLibrary(fmu->handle);
#else
    dlclose(fmu->handle);
#endif
    free(fmu->xml);
    free(fmu->guid);
    free(fmu->identifier);
    free(fmu->uri);
}

/* Prints every message; notes the instantiation's "resources in DIR", which says that the
   FMU understood the resource location (an unusable one is logged as a warning). */
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    Fmu *fmu = env;
    fprintf(stderr, "[%s %s %d] %s\n", name, category, (int)status, message);
    if (fmu && status == fmi2OK && strstr(message, "fmi2Instantiate: resources in ")) fmu->resources_seen = 1;
}

static void initialize(Fmu *fmu) {
    CHECK(fmu->setup_experiment(fmu->c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(fmu->enter_initialization_mode(fmu->c));
    CHECK(fmu->exit_initialization_mode(fmu->c));
}

static void instantiate(Fmu *fmu) {
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, fmu};
    fmu->callbacks = callbacks;
    fmu->c = fmu->instantiate(fmu->label, fmi2CoSimulation, fmu->guid, fmu->uri, &fmu->callbacks, fmi2False,
                              fmi2True);
    if (!fmu->c) die("fmi2Instantiate returned NULL for", fmu->label);
    if (!fmu->resources_seen) {
        fprintf(stderr, "fmi_master: %s did not accept the resource location %s\n", fmu->label, fmu->uri);
        failures++;
    }
    initialize(fmu);
}

/* ---- the co-simulation ---------------------------------------------------------------------- */

#define N_PLANT_OUT 5
#define N_EST_OUT 6
#define N_COLUMNS (2 + N_PLANT_OUT + N_EST_OUT + 1)

static const char *PLANT_OUTPUTS[N_PLANT_OUT] = {"motor_angle", "motor_current_q", "motor_speed", "clamp_force",
                                                 "clamp_force_sensor"};
static const char *ESTIMATOR_OUTPUTS[N_EST_OUT] = {"clamp_force",      "clamp_force_stiffness", "clamp_force_torque",
                                                   "kalman_gain",      "error_covariance",      "innovation"};
static const char *HEADER = "time,force_demand,motor_angle,motor_current_q,motor_speed,clamp_force,"
                            "clamp_force_sensor,clamp_force_estimate,clamp_force_stiffness,clamp_force_torque,"
                            "kalman_gain,error_covariance,innovation,estimator_status";

typedef struct {
    fmi2ValueReference demand, plant_out[N_PLANT_OUT], est_in[2], est_out[N_EST_OUT], status;
} Refs;

typedef struct {
    fmi2FMUstate plant, estimator;
    fmi2Byte *plant_blob, *estimator_blob;
    size_t plant_size, estimator_size;
} Saved;

static long warnings = 0;

static void step_status(fmi2Status s, const char *who, int k) {
    if (s == fmi2Warning) warnings++;
    else if (s != fmi2OK) {
        fprintf(stderr, "fmi_master: %s fmi2DoStep at k = %d returned %d\n", who, k, (int)s);
        failures++;
    }
}

/* Steps k0..k1-1. Stores the rows in `rows` (compare == 0) or counts the rows that differ
   from it bit for bit (compare == 1; returns the count). Saves the states at k == save_at. */
static long run(Fmu *plant, Fmu *est, const Refs *r, const double *demand, int k0, int k1, double *rows,
                int compare, Saved *saved, int save_at) {
    long differ = 0;
    for (int k = k0; k < k1; k++) {
        if (saved && k == save_at) {
            CHECK(plant->get_fmu_state(plant->c, &saved->plant));
            CHECK(est->get_fmu_state(est->c, &saved->estimator));
            CHECK(plant->serialized_fmu_state_size(plant->c, saved->plant, &saved->plant_size));
            CHECK(est->serialized_fmu_state_size(est->c, saved->estimator, &saved->estimator_size));
            saved->plant_blob = malloc(saved->plant_size);
            saved->estimator_blob = malloc(saved->estimator_size);
            CHECK(plant->serialize_fmu_state(plant->c, saved->plant, saved->plant_blob, saved->plant_size));
            CHECK(est->serialize_fmu_state(est->c, saved->estimator, saved->estimator_blob, saved->estimator_size));
        }
        double t = k * H, row[N_COLUMNS];
        fmi2Integer status = 0;
        row[0] = t;
        row[1] = demand[k];
        CHECK(plant->set_real(plant->c, &r->demand, 1, &demand[k]));
        CHECK(plant->get_real(plant->c, r->plant_out, N_PLANT_OUT, &row[2]));
        CHECK(est->set_real(est->c, r->est_in, 2, &row[2]));
        step_status(est->do_step(est->c, t, H, fmi2False), "estimator", k);
        CHECK(est->get_real(est->c, r->est_out, N_EST_OUT, &row[2 + N_PLANT_OUT]));
        CHECK(est->get_integer(est->c, &r->status, 1, &status));
        row[N_COLUMNS - 1] = (double)status;
        double *stored = &rows[(size_t)k * N_COLUMNS];
        if (!compare)
            memcpy(stored, row, sizeof row);
        else if (memcmp(stored, row, sizeof row) != 0) {
            if (differ == 0) fprintf(stderr, "fmi_master: first differing row at k = %d\n", k);
            differ++;
        }
        step_status(plant->do_step(plant->c, t, H, fmi2False), "plant", k);
    }
    return differ;
}

static double *read_profile(const char *path, int *n_out) {
    FILE *f = fopen(path, "rb");
    if (!f) die("cannot open", path);
    char line[512];
    if (!fgets(line, sizeof line, f)) die("empty profile", path);
    line[strcspn(line, "\r\n")] = '\0';
    if (strcmp(line, "time,force_demand") != 0) die("profile header is not time,force_demand", line);
    size_t cap = 1 << 16, n = 0;
    double *demand = malloc(cap * sizeof *demand);
    while (fgets(line, sizeof line, f)) {
        if (line[0] == '\n' || line[0] == '\r' || line[0] == '\0') continue;
        char *end;
        double t = strtod(line, &end);
        if (*end != ',') die("bad profile line", line);
        double d = strtod(end + 1, &end);
        if (*end != '\n' && *end != '\r' && *end != '\0') die("bad profile line", line);
        /* The master computes t = k*h itself: the profile must be sampled on that very grid. */
        if (t != (double)n * H) die("profile is not on the k*h grid at", line);
        if (n == cap) demand = realloc(demand, (cap *= 2) * sizeof *demand);
        demand[n++] = d;
    }
    fclose(f);
    if (n < 2) die("profile has fewer than two rows", path);
    *n_out = (int)n;
    return demand;
}

static void write_csv(const char *path, const double *rows, int n) {
    FILE *f = fopen(path, "wb"); /* binary: "\n", also on windows */
    if (!f) die("cannot write", path);
    fprintf(f, "%s\n", HEADER);
    for (int k = 0; k < n; k++) {
        const double *row = &rows[(size_t)k * N_COLUMNS];
        for (int i = 0; i < N_COLUMNS - 1; i++) fprintf(f, "%.17g,", row[i]);
        fprintf(f, "%d\n", (int)row[N_COLUMNS - 1]);
    }
    if (fclose(f) != 0) die("cannot write", path);
}

static void report(const char *what, long differ) {
    printf("%s %s\n", what, differ == 0 ? "identical" : "DIFFERENT");
    if (differ) {
        fprintf(stderr, "fmi_master: %s: %ld rows differ from the first run\n", what, differ);
        failures++;
    }
}

/* A recording with the columns of HEADER, time = k*h; returns its rows (n_out of them). */
static double *read_recording(const char *path, int *n_out) {
    FILE *f = fopen(path, "rb");
    if (!f) die("cannot open", path);
    char line[4096];
    if (!fgets(line, sizeof line, f)) die("empty recording", path);
    line[strcspn(line, "\r\n")] = '\0';
    if (strcmp(line, HEADER) != 0) die("recording header is not", HEADER);
    size_t cap = 1 << 16, n = 0;
    double *rows = malloc(cap * N_COLUMNS * sizeof *rows);
    while (fgets(line, sizeof line, f)) {
        if (line[0] == '\n' || line[0] == '\r' || line[0] == '\0') continue;
        if (n == cap) rows = realloc(rows, (cap *= 2) * N_COLUMNS * sizeof *rows);
        double *row = &rows[n * N_COLUMNS];
        char *p = line;
        for (int i = 0; i < N_COLUMNS; i++) {
            char *end;
            row[i] = strtod(p, &end);
            int last = i + 1 == N_COLUMNS;
            if (end == p || (!last && *end != ',') || (last && *end != '\n' && *end != '\r' && *end != '\0'))
                die("bad recording line", line);
            p = end + 1;
        }
        if (row[0] != (double)n * H) die("recording is not on the k*h grid at", line);
        n++;
    }
    fclose(f);
    if (n < 1) die("recording has no rows", path);
    *n_out = (int)n;
    return rows;
}

static int replay(int argc, char **argv) {
    if (argc != 5 && argc != 6) {
        fprintf(stderr, "usage: %s --replay ESTIMATOR_DIR RECORDING_CSV OUT_CSV [ESTIMATOR_LIB]\n", argv[0]);
        return 2;
    }
    int n = 0;
    double *rows = read_recording(argv[3], &n);
    Fmu est;
    load(&est, "estimator", argv[2], argc == 6 ? argv[5] : NULL);
    fmi2ValueReference in[2], out[N_EST_OUT], status_vr;
    in[0] = value_reference(est.xml, "estimator", "motor_angle");
    in[1] = value_reference(est.xml, "estimator", "motor_current_q");
    for (int i = 0; i < N_EST_OUT; i++) out[i] = value_reference(est.xml, "estimator", ESTIMATOR_OUTPUTS[i]);
    status_vr = value_reference(est.xml, "estimator", "estimator_status");
    instantiate(&est);
    for (int k = 0; k < n; k++) {
        double *row = &rows[(size_t)k * N_COLUMNS];
        fmi2Integer status = 0;
        CHECK(est.set_real(est.c, in, 2, &row[2]));
        step_status(est.do_step(est.c, row[0], H, fmi2True), "estimator", k);
        CHECK(est.get_real(est.c, out, N_EST_OUT, &row[2 + N_PLANT_OUT]));
        CHECK(est.get_integer(est.c, &status_vr, 1, &status));
        row[N_COLUMNS - 1] = (double)status;
    }
    write_csv(argv[4], rows, n);
    CHECK(est.terminate(est.c));
    est.free_instance(est.c);
    unload(&est);
    free(rows);
    printf("rows %d\nwarnings %ld\nfailures %d\n", n, warnings, failures);
    return failures == 0 ? 0 : 1;
}

int main(int argc, char **argv) {
    if (argc >= 2 && strcmp(argv[1], "--replay") == 0) return replay(argc, argv);
    if (argc != 5 && argc != 7) {
        fprintf(stderr, "usage: %s PLANT_DIR ESTIMATOR_DIR PROFILE_CSV OUT_CSV [PLANT_LIB ESTIMATOR_LIB]\n", argv[0]);
        return 2;
    }
    int n = 0;
    double *demand = read_profile(argv[3], &n);
    Fmu plant, est;
    load(&plant, "plant", argv[1], argc == 7 ? argv[5] : NULL);
    load(&est, "estimator", argv[2], argc == 7 ? argv[6] : NULL);
    Refs r;
    r.demand = value_reference(plant.xml, "plant", "force_demand");
    for (int i = 0; i < N_PLANT_OUT; i++) r.plant_out[i] = value_reference(plant.xml, "plant", PLANT_OUTPUTS[i]);
    r.est_in[0] = value_reference(est.xml, "estimator", "motor_angle");
    r.est_in[1] = value_reference(est.xml, "estimator", "motor_current_q");
    for (int i = 0; i < N_EST_OUT; i++) r.est_out[i] = value_reference(est.xml, "estimator", ESTIMATOR_OUTPUTS[i]);
    r.status = value_reference(est.xml, "estimator", "estimator_status");

    instantiate(&plant);
    instantiate(&est);
    double *rows = malloc((size_t)n * N_COLUMNS * sizeof *rows);
    if (!rows) die("out of memory", NULL);
    int half = n / 2;
    Saved saved = {0};
    run(&plant, &est, &r, demand, 0, n, rows, 0, &saved, half);
    write_csv(argv[4], rows, n);
    printf("rows %d\nstate_bytes plant %lu estimator %lu\n", n, (unsigned long)saved.plant_size,
           (unsigned long)saved.estimator_size);

    CHECK(plant.set_fmu_state(plant.c, saved.plant));
    CHECK(est.set_fmu_state(est.c, saved.estimator));
    report("set_fmu_state", run(&plant, &est, &r, demand, half, n, rows, 1, NULL, -1));

    fmi2FMUstate plant_copy = NULL, est_copy = NULL;
    CHECK(plant.deserialize_fmu_state(plant.c, saved.plant_blob, saved.plant_size, &plant_copy));
    CHECK(est.deserialize_fmu_state(est.c, saved.estimator_blob, saved.estimator_size, &est_copy));
    CHECK(plant.set_fmu_state(plant.c, plant_copy));
    CHECK(est.set_fmu_state(est.c, est_copy));
    report("deserialized_state", run(&plant, &est, &r, demand, half, n, rows, 1, NULL, -1));
    CHECK(plant.free_fmu_state(plant.c, &saved.plant));
    CHECK(est.free_fmu_state(est.c, &saved.estimator));
    CHECK(plant.free_fmu_state(plant.c, &plant_copy));
    CHECK(est.free_fmu_state(est.c, &est_copy));
    free(saved.plant_blob);
    free(saved.estimator_blob);

    CHECK(plant.reset(plant.c));
    CHECK(est.reset(est.c));
    initialize(&plant);
    initialize(&est);
    report("reset_rerun", run(&plant, &est, &r, demand, 0, n, rows, 1, NULL, -1));

    CHECK(plant.terminate(plant.c));
    CHECK(est.terminate(est.c));
    plant.free_instance(plant.c);
    est.free_instance(est.c);
    unload(&plant);
    unload(&est);
    free(rows);
    free(demand);
    printf("warnings %ld\nfailures %d\n", warnings, failures);
    return failures == 0 ? 0 : 1;
}
