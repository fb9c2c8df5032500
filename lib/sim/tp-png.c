/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-png.c — 8-bit grey PNG files through libpng. */
#include <tagpose/tp-render.h>

#include <errno.h>
#include <string.h>

#include <glib/gstdio.h>
#include <png.h>

#include <tagpose/tp-error.h>

/* libpng reports errors through a callback that must not return: it records the message
 * here and jumps back to the caller's setjmp. */
typedef struct {
  char message[256];
} PngErrorSink;

static void
on_png_error (png_structp png, png_const_charp message)
{
  PngErrorSink *sink = png_get_error_ptr (png);
  g_strlcpy (sink->message, message, sizeof (sink->message));
  png_longjmp (png, 1);
}

static void
on_png_warning (png_structp png, png_const_charp message)
{
  /* Warnings (e.g. an unknown ancillary chunk) do not affect the pixels. */
}

gboolean
tp_write_png_gray8 (const char *path, const guint8 *data, int width, int height,
    int stride, GError **error)
{
  PngErrorSink sink = { "" };
  png_structp png = NULL;
  png_infop info = NULL;
  FILE *fp;

  if (path == NULL || data == NULL || width <= 0 || height <= 0 || stride < width) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
        "%s: cannot write a %d×%d image with stride %d", path ? path : "(no file)", width,
        height, stride);
    return FALSE;
  }
  fp = g_fopen (path, "wb");
  if (fp == NULL) {
    int saved = errno;
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO, "%s: %s", path, g_strerror (saved));
    return FALSE;
  }

  png = png_create_write_struct (PNG_LIBPNG_VER_STRING, &sink, on_png_error, on_png_warning);
  if (png != NULL)
    info = png_create_info_struct (png);
  if (png == NULL || info == NULL) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_FAILED, "%s: libpng could not start", path);
    png_destroy_write_struct (&png, NULL);
    fclose (fp);
    return FALSE;
  }
  if (setjmp (png_jmpbuf (png))) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO, "%s: %s", path, sink.message);
    png_destroy_write_struct (&png, &info);
    fclose (fp);
    return FALSE;
  }

  png_init_io (png, fp);
  /* Synthetic frames are written by the thousand: fast compression is worth more than size. */
  png_set_compression_level (png, 3);
  png_set_IHDR (png, info, width, height, 8, PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE,
      PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info (png, info);
  for (int v = 0; v < height; v++)
    png_write_row (png, data + (gsize) v * stride);
  png_write_end (png, NULL);
  png_destroy_write_struct (&png, &info);

  if (fclose (fp) != 0) {
    int saved = errno;
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO, "%s: %s", path, g_strerror (saved));
    return FALSE;
  }
  return TRUE;
}

guint8 *
tp_read_png_gray8 (const char *path, int *width, int *height, GError **error)
{
  PngErrorSink sink = { "" };
  png_structp png = NULL;
  png_infop info = NULL;
  png_byte signature[8];
  /* volatile: assigned after setjmp and freed after a longjmp. */
  guint8 *volatile data = NULL;
  png_bytep *volatile rows = NULL;
  png_uint_32 w, h;
  FILE *fp;

  if (path == NULL || width == NULL || height == NULL) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "PNG read: no file or size given");
    return NULL;
  }
  fp = g_fopen (path, "rb");
  if (fp == NULL) {
    int saved = errno;
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO, "%s: %s", path, g_strerror (saved));
    return NULL;
  }
  if (fread (signature, 1, sizeof (signature), fp) != sizeof (signature)
      || png_sig_cmp (signature, 0, sizeof (signature)) != 0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s: not a PNG file", path);
    fclose (fp);
    return NULL;
  }

  png = png_create_read_struct (PNG_LIBPNG_VER_STRING, &sink, on_png_error, on_png_warning);
  if (png != NULL)
    info = png_create_info_struct (png);
  if (png == NULL || info == NULL) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_FAILED, "%s: libpng could not start", path);
    png_destroy_read_struct (&png, NULL, NULL);
    fclose (fp);
    return NULL;
  }
  if (setjmp (png_jmpbuf (png))) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s: %s", path, sink.message);
    png_destroy_read_struct (&png, &info, NULL);
    g_free (data);
    g_free (rows);
    fclose (fp);
    return NULL;
  }

  png_init_io (png, fp);
  png_set_sig_bytes (png, sizeof (signature));
  png_read_info (png, info);

  /* Everything to 8-bit grey: palettes and low bit depths expand, 16 bits are scaled, alpha
   * is dropped (not composited) and colour becomes luma with libpng's default weights. */
  png_set_expand (png);
  png_set_scale_16 (png);
  png_set_strip_alpha (png);
  if (png_get_color_type (png, info) & PNG_COLOR_MASK_COLOR)
    png_set_rgb_to_gray_fixed (png, 1, -1, -1);
  png_set_interlace_handling (png);
  png_read_update_info (png, info);

  w = png_get_image_width (png, info);
  h = png_get_image_height (png, info);
  if (png_get_channels (png, info) != 1 || png_get_bit_depth (png, info) != 8
      || w > G_MAXINT / MAX (h, 1)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s: unsupported PNG layout", path);
    png_destroy_read_struct (&png, &info, NULL);
    fclose (fp);
    return NULL;
  }

  data = g_malloc ((gsize) w * h);
  rows = g_new (png_bytep, h);
  for (png_uint_32 v = 0; v < h; v++)
    rows[v] = data + (gsize) v * w;
  png_read_image (png, rows);
  png_read_end (png, NULL);

  png_destroy_read_struct (&png, &info, NULL);
  g_free (rows);
  fclose (fp);
  *width = (int) w;
  *height = (int) h;
  return data;
}
