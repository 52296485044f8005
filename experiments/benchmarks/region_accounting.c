// Where the threads of an OpenMP run spend their time, region by region, without sampling.
//
// Loaded with LD_PRELOAD before libgomp, this library stands in for the entry points that GCC's
// OpenMP code calls (GOMP_parallel, which starts every parallel region of the kernel, and the calls
// that wait: GOMP_barrier, GOMP_loop_end, GOMP_critical_start, GOMP_atomic_start), hands each call
// on to libgomp, and adds up clock readings per region, keyed by the region's outlined function:
//   calls      how many times the region ran,
//   wall       from the fork to the join, read by the thread that forks,
//   busy[t]    the time thread t of the team spent inside the region's body,
//   waited[t]  of that, the time thread t spent in barriers, critical sections and atomic locks,
// and, per pair of consecutive regions forked by one thread, the time between the join of the
// first and the fork of the second (the serial code there, while the other threads idle).
// A team thread's time in the region is then busy - waited working and wall - busy + waited idle.
// Records go to one of kSets sets chosen by region_accounting_start(set), so that a benchmark can
// keep its modes apart in one process (experiments/benchmarks/region_accounting.py). Nested regions
// (a region forked inside another one) are handed on untimed. Clock: CLOCK_MONOTONIC, about 20 ns a
// reading, two per region and thread and two per wait; the kernel's step has about 40 regions and
// 40 waits, so the accounting adds some microseconds to a step of milliseconds.
//
// A benchmark tool, written for libgomp (GCC); it asserts nothing.
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

enum { kSets = 8, kRegions = 512, kGaps = 2048, kThreads = 8 };

typedef struct {
  void* fn;
  long calls;
  int64_t wall, busy[kThreads], waited[kThreads];
} Region;

typedef struct {
  void *before, *after;
  long count;
  int64_t ns;
} Gap;

static Region regions[kSets][kRegions];
static Gap gaps[kSets][kGaps];
static int64_t accounted_ns[kSets];
static pthread_mutex_t insert_lock = PTHREAD_MUTEX_INITIALIZER;
static atomic_int active_set = -1;  // -1: not accounting
static int64_t started_ns;

// Per thread: the region whose body it runs (NULL outside any), its place in that team, and for a
// thread that forks, the last region it joined and when.
static __thread Region* current;
static __thread int team_place;
static __thread void* last_joined;
static __thread int64_t last_join_ns;

static int64_t now_ns(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (int64_t)t.tv_sec * 1000000000LL + t.tv_nsec;
}

static void* runtime_symbol(const char* name) {
  // The extension loads libgomp with its own (local) scope, where RTLD_NEXT does not look.
  static void* runtime;
  if (!runtime) runtime = dlopen("libgomp.so.1", RTLD_LAZY | RTLD_NOLOAD);
  if (!runtime) runtime = dlopen("libgomp.so.1", RTLD_LAZY);
  void* symbol = runtime ? dlsym(runtime, name) : NULL;
  if (!symbol) {
    fprintf(stderr, "region_accounting: libgomp's %s not found (%s)\n", name, dlerror());
    _exit(70);
  }
  return symbol;
}

static void add(int64_t* total, int64_t ns) { __atomic_fetch_add(total, ns, __ATOMIC_RELAXED); }

static Region* region_of(int set, void* fn) {
  const uintptr_t home = ((uintptr_t)fn >> 4) % kRegions;
  for (int i = 0; i < kRegions; ++i) {
    Region* r = &regions[set][(home + i) % kRegions];
    void* key = __atomic_load_n(&r->fn, __ATOMIC_ACQUIRE);
    if (key == fn) return r;
    if (key == NULL) {
      pthread_mutex_lock(&insert_lock);  // (another thread may be inserting the same region)
      if (r->fn == NULL) __atomic_store_n(&r->fn, fn, __ATOMIC_RELEASE);
      pthread_mutex_unlock(&insert_lock);
      if (r->fn == fn) return r;
    }
  }
  return NULL;  // table full: the region goes unaccounted
}

static void add_gap(int set, void* before, void* after, int64_t ns) {
  const uintptr_t home = (((uintptr_t)before >> 4) * 31 + ((uintptr_t)after >> 4)) % kGaps;
  pthread_mutex_lock(&insert_lock);
  for (int i = 0; i < kGaps; ++i) {
    Gap* g = &gaps[set][(home + i) % kGaps];
    if (g->before == NULL) {
      g->before = before;
      g->after = after;
    }
    if (g->before == before && g->after == after) {
      g->count += 1;
      g->ns += ns;
      break;
    }
  }
  pthread_mutex_unlock(&insert_lock);
}

typedef struct {
  void (*body)(void*);
  void* data;
  Region* region;
} Fork;

static int (*omp_thread_num)(void);

static void timed_body(void* argument) {
  const Fork* fork = argument;
  const int place = omp_thread_num();
  current = place < kThreads ? fork->region : NULL;
  team_place = place;
  const int64_t begin = now_ns();
  fork->body(fork->data);
  if (current) add(&current->busy[place], now_ns() - begin);
  current = NULL;
}

void GOMP_parallel(void (*body)(void*), void* data, unsigned threads, unsigned flags) {
  static void (*real)(void (*)(void*), void*, unsigned, unsigned);
  if (!real) {
    omp_thread_num = (int (*)(void))runtime_symbol("omp_get_thread_num");
    real = (void (*)(void (*)(void*), void*, unsigned, unsigned))runtime_symbol("GOMP_parallel");
  }
  const int set = atomic_load(&active_set);
  Region* region = set >= 0 && current == NULL ? region_of(set, (void*)body) : NULL;
  if (!region) {
    real(body, data, threads, flags);
    return;
  }
  const int64_t fork_ns = now_ns();
  if (last_joined) add_gap(set, last_joined, (void*)body, fork_ns - last_join_ns);
  Fork fork = {body, data, region};
  real(timed_body, &fork, threads, flags);
  const int64_t join_ns = now_ns();
  __atomic_fetch_add(&region->calls, 1, __ATOMIC_RELAXED);
  add(&region->wall, join_ns - fork_ns);
  last_joined = (void*)body;
  last_join_ns = join_ns;
}

#define TIMED_WAIT(call)                                          \
  do {                                                            \
    if (!current) {                                               \
      call;                                                       \
    } else {                                                      \
      Region* r = current;                                        \
      const int place = team_place;                               \
      const int64_t begin = now_ns();                             \
      call;                                                       \
      add(&r->waited[place], now_ns() - begin);                   \
    }                                                             \
  } while (0)

// A wait of libgomp that takes and returns nothing, handed on and timed.
#define TIMED_VOID_WAIT(name)                                            \
  void name(void) {                                                      \
    static void (*real)(void);                                           \
    if (!real) real = (void (*)(void))runtime_symbol(#name);             \
    TIMED_WAIT(real());                                                  \
  }

TIMED_VOID_WAIT(GOMP_barrier)
TIMED_VOID_WAIT(GOMP_critical_start)
// (The lock of atomic updates the hardware cannot make in one instruction, which reductions may take.)
TIMED_VOID_WAIT(GOMP_atomic_start)

_Bool GOMP_loop_end(void) {
  static _Bool (*real)(void);
  if (!real) real = (_Bool(*)(void))runtime_symbol("GOMP_loop_end");
  _Bool cancelled = 0;
  TIMED_WAIT(cancelled = real());
  return cancelled;
}

// The interface the benchmark calls through ctypes.
void region_accounting_reset(void) {
  memset(regions, 0, sizeof regions);
  memset(gaps, 0, sizeof gaps);
  memset(accounted_ns, 0, sizeof accounted_ns);
}

int region_accounting_start(int set) {
  if (set < 0 || set >= kSets) return -1;
  last_joined = NULL;
  started_ns = now_ns();
  atomic_store(&active_set, set);
  return 0;
}

void region_accounting_stop(void) {
  const int set = atomic_exchange(&active_set, -1);
  if (set >= 0) accounted_ns[set] += now_ns() - started_ns;
}

// Between two steps: the time to the next fork is the caller's own (the Python loop), not the step's.
void region_accounting_step_boundary(void) { last_joined = NULL; }

// One line per region and per gap; addresses as offsets into their module (for addr2line).
int region_accounting_write(const char* path, int set) {
  if (set < 0 || set >= kSets) return -1;
  FILE* out = fopen(path, "w");
  if (!out) return -1;
  fprintf(out, "accounted %lld threads %d\n", (long long)accounted_ns[set], (int)kThreads);
  for (int i = 0; i < kRegions; ++i) {
    const Region* r = &regions[set][i];
    if (!r->fn || r->calls == 0) continue;
    Dl_info info;
    const int known = dladdr(r->fn, &info);
    fprintf(out, "region %s 0x%lx %ld %lld", known ? info.dli_fname : "?",
            (unsigned long)((uintptr_t)r->fn - (known ? (uintptr_t)info.dli_fbase : 0)), r->calls, (long long)r->wall);
    for (int t = 0; t < kThreads; ++t) fprintf(out, " %lld %lld", (long long)r->busy[t], (long long)r->waited[t]);
    fprintf(out, "\n");
  }
  for (int i = 0; i < kGaps; ++i) {
    const Gap* g = &gaps[set][i];
    if (!g->before) continue;
    Dl_info before, after;
    const int known = dladdr(g->before, &before) && dladdr(g->after, &after);
    fprintf(out, "gap %s 0x%lx 0x%lx %ld %lld\n", known ? before.dli_fname : "?",
            (unsigned long)((uintptr_t)g->before - (known ? (uintptr_t)before.dli_fbase : 0)),
            (unsigned long)((uintptr_t)g->after - (known ? (uintptr_t)after.dli_fbase : 0)), g->count,
            (long long)g->ns);
  }
  fclose(out);
  return 0;
}
