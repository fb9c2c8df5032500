/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-camera-cv.cpp — camera calibration files through cv::FileStorage (YAML, XML, JSON).
 *
 * Files are read and written by GLib and parsed in memory, so I/O errors carry strerror and
 * OpenCV never logs about missing files. Every cv::Exception is caught here: none crosses the
 * C API.
 */
#include <tagpose/tp-camera.h>
#include <tagpose/tp-error.h>

#include <cmath>
#include <string>

#include <opencv2/core.hpp>
#include "tp-cxx-guard.h"

static const int allowed_n_dist[] = { 0, 4, 5, 8, 12, 14 };

/* Reads the matrix at @key as CV_64F, one channel. FALSE with an error naming the field when it
 * is absent or is not a matrix. */
static gboolean
read_matrix (const cv::FileStorage &fs, const char *path, const char *key, cv::Mat &out,
    GError **error)
{
  cv::FileNode node = fs[key];
  cv::Mat m;

  if (node.isNone ()) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s: missing %s", path, key);
    return FALSE;
  }
  try {
    node >> m;
  } catch (const cv::Exception &e) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s: %s is not a matrix (%s)", path, key,
        e.err.c_str ());
    return FALSE;
  }
  if (m.channels () != 1) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s: %s is not a matrix", path, key);
    return FALSE;
  }
  m.convertTo (out, CV_64F);
  for (int r = 0; r < out.rows; r++)
    for (int c = 0; c < out.cols; c++)
      if (!std::isfinite (out.at<double> (r, c))) {
        g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s: %s has a non-finite entry", path,
            key);
        return FALSE;
      }
  return TRUE;
}

/* Reads the image dimension at @key: a positive integer. */
static gboolean
read_dimension (const cv::FileStorage &fs, const char *path, const char *key, int *out,
    GError **error)
{
  cv::FileNode node = fs[key];

  if (node.isNone ()) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s: missing %s", path, key);
    return FALSE;
  }
  if (!node.isInt () || (int) node <= 0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s: %s must be a positive integer", path,
        key);
    return FALSE;
  }
  *out = (int) node;
  return TRUE;
}

/* Fills @cam from an open storage; @cam is only written on success. */
static gboolean
read_camera (const cv::FileStorage &fs, const char *path, TpCamera *cam, GError **error)
{
  TpCamera result = { };
  cv::Mat K, D;
  gboolean n_dist_allowed = FALSE;

  if (!read_matrix (fs, path, "camera_matrix", K, error))
    return FALSE;
  if (K.rows != 3 || K.cols != 3) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s: camera_matrix must be 3x3", path);
    return FALSE;
  }
  for (int i = 0; i < 9; i++)
    result.K[i] = K.at<double> (i / 3, i % 3);
  /* OpenCV's projection ignores skew; refuse it rather than silently drop it. */
  if (result.K[1] != 0.0 || result.K[3] != 0.0 || result.K[6] != 0.0 || result.K[7] != 0.0
      || result.K[8] != 1.0) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE,
        "%s: camera_matrix must be [fx 0 cx; 0 fy cy; 0 0 1] (no skew)", path);
    return FALSE;
  }
  if (!(result.K[0] > 0.0) || !(result.K[4] > 0.0)) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE,
        "%s: camera_matrix fx and fy must be positive", path);
    return FALSE;
  }

  if (!read_matrix (fs, path, "distortion_coefficients", D, error))
    return FALSE;
  for (int n : allowed_n_dist)
    n_dist_allowed |= (int) D.total () == n;
  if ((D.rows > 1 && D.cols > 1) || !n_dist_allowed) {
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE,
        "%s: distortion_coefficients must be 1xN or Nx1 with N = 0, 4, 5, 8, 12 or 14 "
        "(got %dx%d)", path, D.rows, D.cols);
    return FALSE;
  }
  result.n_dist = (int) D.total ();
  for (int i = 0; i < result.n_dist; i++)
    result.dist[i] = D.at<double> (i);

  if (!read_dimension (fs, path, "image_width", &result.width, error)
      || !read_dimension (fs, path, "image_height", &result.height, error))
    return FALSE;

  *cam = result;
  return TRUE;
}

gboolean
tp_camera_load (const char *path, TpCamera *cam, GError **error)
{
  return tp_cxx_guard (path, error, [&] () -> gboolean {
    GError *file_error = NULL;
    char *contents = NULL;
    gsize length = 0;
    gboolean ok = FALSE;

    if (!g_file_get_contents (path, &contents, &length, &file_error)) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO, "%s", file_error->message);
      g_error_free (file_error);
      return FALSE;
    }

    if (length == 0) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s: empty file", path);
      g_free (contents);
      return FALSE;
    }
    try {
      cv::FileStorage fs (std::string (contents, length),
          cv::FileStorage::READ | cv::FileStorage::MEMORY);
      if (!fs.isOpened () || !fs.root ().isMap ())
        g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE,
            "%s: not an OpenCV calibration file (YAML, XML or JSON)", path);
      else
        ok = read_camera (fs, path, cam, error);
    } catch (const cv::Exception &e) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE,
          "%s: not an OpenCV calibration file (%s); YAML files must start with %%YAML:1.0",
          path, e.err.c_str ());
    }
    g_free (contents);
    return ok;
  });
}

/* The FileStorage format for @path's extension, or -1. */
static int
format_for_path (const char *path)
{
  static const struct { const char *ext; int format; } formats[] = {
    { ".yml", cv::FileStorage::FORMAT_YAML },
    { ".yaml", cv::FileStorage::FORMAT_YAML },
    { ".xml", cv::FileStorage::FORMAT_XML },
    { ".json", cv::FileStorage::FORMAT_JSON },
  };
  char *lower = g_ascii_strdown (path, -1);
  int format = -1;

  for (const auto &f : formats)
    if (g_str_has_suffix (lower, f.ext))
      format = f.format;
  g_free (lower);
  return format;
}

gboolean
tp_camera_save (const TpCamera *cam, const char *path, GError **error)
{
  return tp_cxx_guard (path, error, [&] () -> gboolean {
    int format = format_for_path (path);
    GError *file_error = NULL;
    std::string text;

    if (format < 0) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG,
          "%s: unknown calibration file extension (use .yml, .yaml, .xml or .json)", path);
      return FALSE;
    }
    if (cam->n_dist < 0 || cam->n_dist > TP_CAMERA_MAX_DIST) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_INVALID_ARG, "%s: invalid n_dist %d", path,
          cam->n_dist);
      return FALSE;
    }

    try {
      cv::FileStorage fs (std::string (), cv::FileStorage::WRITE | cv::FileStorage::MEMORY | format);
      fs << "image_width" << cam->width;
      fs << "image_height" << cam->height;
      fs << "camera_matrix" << cv::Mat (3, 3, CV_64F, (void *) cam->K);
      fs << "distortion_coefficients" << cv::Mat (1, cam->n_dist, CV_64F, (void *) cam->dist);
      text = fs.releaseAndGetString ();
    } catch (const cv::Exception &e) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_FAILED, "%s: cannot format calibration: %s", path,
          e.err.c_str ());
      return FALSE;
    }

    if (!g_file_set_contents (path, text.c_str (), (gssize) text.size (), &file_error)) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_IO, "%s: %s", path, file_error->message);
      g_error_free (file_error);
      return FALSE;
    }
    return TRUE;
  });
}
