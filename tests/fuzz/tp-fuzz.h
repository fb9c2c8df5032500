/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-fuzz.h — what the libFuzzer harnesses share: the input as a file, a byte reader, and
 * invariant checks that abort (so libFuzzer reports them as crashes with the input).
 *
 * Header-only: each harness is one C file (tests/fuzz/meson.build) and includes it first. */
#pragma once

#ifndef _GNU_SOURCE
#define _GNU_SOURCE   /* memfd_create */
#endif

#include <glib.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <sys/mman.h>
#include <glib/gstdio.h>

/* UBSan stops at the first report, so that libFuzzer keeps the input (clang's default is to
 * print and carry on). Read by the UBSan runtime at start-up; UBSAN_OPTIONS still override. */
const char *__ubsan_default_options (void);
const char *
__ubsan_default_options (void)
{
  return "halt_on_error=1:print_stacktrace=1";
}

/* Prints "fuzz invariant: MESSAGE (file:line)" and aborts: libFuzzer saves the input. */
#define tp_fuzz_check(cond, ...) \
  do { \
    if (!(cond)) { \
      fprintf (stderr, "fuzz invariant failed at %s:%d: %s: ", __FILE__, __LINE__, #cond); \
      fprintf (stderr, __VA_ARGS__); \
      fputc ('\n', stderr); \
      abort (); \
    } \
  } while (0)

/* A loader that returned nothing must have set @error, and its message must start with
 * "PATH:" (the file, then the line where it has one). Frees @error. */
#define tp_fuzz_check_load_error(error, path) \
  do { \
    tp_fuzz_check ((error) != NULL, "NULL without an error"); \
    tp_fuzz_check (g_str_has_prefix ((error)->message, (path)) \
        && (error)->message[strlen (path)] == ':', \
        "the error does not start with the file: %s", (error)->message); \
    g_clear_error (&(error)); \
  } while (0)

/* A memory file (memfd) with a path the parsers can open: /proc/self/fd/N. Reused for every
 * input, so no file system is touched. */
typedef struct {
  int fd;
  char path[64];
} TpFuzzFile;

static inline void
tp_fuzz_file_open (TpFuzzFile *f, const char *name)
{
  f->fd = memfd_create (name, MFD_CLOEXEC);
  if (f->fd < 0) {
    perror ("memfd_create");
    abort ();
  }
  g_snprintf (f->path, sizeof f->path, "/proc/self/fd/%d", f->fd);
}

/* Replaces the file's contents with @size bytes of @data. */
static inline void
tp_fuzz_file_set (TpFuzzFile *f, const void *data, size_t size)
{
  const char *p = data;
  off_t off = 0;

  if (ftruncate (f->fd, 0) != 0) {
    perror ("ftruncate");
    abort ();
  }
  while ((size_t) off < size) {
    ssize_t n = pwrite (f->fd, p + off, size - off, off);
    if (n <= 0) {
      perror ("pwrite");
      abort ();
    }
    off += n;
  }
}

/* Reads the fuzzer's bytes as decisions; once they run out every read gives 0, so any input,
 * even an empty one, is a complete test case. */
typedef struct {
  const uint8_t *p;
  size_t n;
} TpFuzzBytes;

static inline uint8_t
tp_fuzz_u8 (TpFuzzBytes *b)
{
  if (b->n == 0)
    return 0;
  b->n--;
  return *b->p++;
}

static inline uint16_t
tp_fuzz_u16 (TpFuzzBytes *b)
{
  uint16_t hi = tp_fuzz_u8 (b);
  return (uint16_t) (hi << 8 | tp_fuzz_u8 (b));
}

static inline uint32_t
tp_fuzz_u32 (TpFuzzBytes *b)
{
  uint32_t hi = tp_fuzz_u16 (b);
  return hi << 16 | tp_fuzz_u16 (b);
}

/* A signed value in [-1, 1] from 16 bits. */
static inline double
tp_fuzz_unit (TpFuzzBytes *b)
{
  return (tp_fuzz_u16 (b) - 32767.5) / 32767.5;
}

/* Any double, bit for bit: NaNs, infinities, denormals, huge values. */
static inline double
tp_fuzz_raw_double (TpFuzzBytes *b)
{
  uint64_t bits = (uint64_t) tp_fuzz_u32 (b) << 32 | tp_fuzz_u32 (b);
  double d;

  memcpy (&d, &bits, sizeof d);
  return d;
}

/* TRUE when all @n values are finite. */
static inline gboolean
tp_fuzz_all_finite (const double *v, int n)
{
  for (int i = 0; i < n; i++)
    if (!isfinite (v[i]))
      return FALSE;
  return TRUE;
}

/* Largest |(R·Rᵀ - I)_ij| of a row-major 3×3 rotation: 0 for a rotation. */
static inline double
tp_fuzz_orthonormality_error (const double R[9])
{
  double worst = 0.0;

  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      double dot = R[3 * i] * R[3 * j] + R[3 * i + 1] * R[3 * j + 1] + R[3 * i + 2] * R[3 * j + 2];
      worst = MAX (worst, fabs (dot - (i == j ? 1.0 : 0.0)));
    }
  return worst;
}

/* The writers replace files by rename (g_file_set_contents), which a memfd cannot do: they
 * write into a private directory on tmpfs (/dev/shm, else the temporary directory), removed
 * at exit. */
static char *tp_fuzz_dir;

static void
tp_fuzz_remove_dir (void)
{
  const char *name;
  GDir *dir = g_dir_open (tp_fuzz_dir, 0, NULL);

  while (dir != NULL && (name = g_dir_read_name (dir)) != NULL) {
    char *path = g_build_filename (tp_fuzz_dir, name, NULL);
    g_unlink (path);
    g_free (path);
  }
  if (dir != NULL)
    g_dir_close (dir);
  g_rmdir (tp_fuzz_dir);
}

/* A path named @name in the private directory; g_free() it. */
static inline char *
tp_fuzz_tmp_path (const char *name)
{
  if (tp_fuzz_dir == NULL) {
    const char *base = g_file_test ("/dev/shm", G_FILE_TEST_IS_DIR) ? "/dev/shm" : g_get_tmp_dir ();
    char *template = g_build_filename (base, "tagpose-fuzz-XXXXXX", NULL);

    tp_fuzz_dir = g_mkdtemp (template);
    if (tp_fuzz_dir == NULL) {
      perror (template);
      abort ();
    }
    atexit (tp_fuzz_remove_dir);
  }
  return g_build_filename (tp_fuzz_dir, name, NULL);
}

static void
tp_fuzz_log_handler (const gchar *domain, GLogLevelFlags level, const gchar *message,
    gpointer data)
{
  /* Messages and debug output say why an input was refused: noise at thousands of inputs a
   * second. Warnings and worse are printed. */
  if (level & (G_LOG_LEVEL_ERROR | G_LOG_LEVEL_CRITICAL | G_LOG_LEVEL_WARNING))
    g_log_default_handler (domain, level, message, data);
}

/* GLib set-up of every harness: a critical (a g_return_if_fail in tagpose, or GLib misused) is
 * a bug and aborts; messages are dropped. */
static inline void
tp_fuzz_init_glib (void)
{
  g_log_set_always_fatal (G_LOG_LEVEL_ERROR | G_LOG_LEVEL_CRITICAL);
  g_log_set_default_handler (tp_fuzz_log_handler, NULL);
}
