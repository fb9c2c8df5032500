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
#include <cstdarg>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include "tp-cxx-guard.h"
#include "tp-text.h"

static const int allowed_n_dist[] = { 0, 4, 5, 8, 12, 14 };

/* The largest rows or cols a calibration matrix has. */
#define MAX_MATRIX_SIDE TP_CAMERA_MAX_DIST

/* The file being read: its name and text, for errors that name the line of a field. */
struct Source {
  const char *path;
  const char *text;
  gsize length;
};

/* Line (1-based) of the first place @key appears as a field name in YAML (`key:`), XML
 * (`<key>`) or JSON (`"key"`), or 0. */
static int
key_line (const Source &src, const char *key)
{
  gsize n = strlen (key);
  int line = 1;

  for (gsize i = 0; i + n <= src.length; i++) {
    if (src.text[i] == '\n')
      line++;
    if (memcmp (src.text + i, key, n) != 0)
      continue;
    char before = i > 0 ? src.text[i - 1] : '\n', after = i + n < src.length ? src.text[i + n] : '\n';
    if (strchr ("\n \t\"<{,", before) != NULL && strchr (":\"> \t", after) != NULL)
      return line;
  }
  return 0;
}

/* Sets a TAGPOSE_ERROR_PARSE "FILE:LINE: message" naming the line of @key ("FILE: message"
 * when the key is not in the text). */
static void G_GNUC_PRINTF (4, 5)
field_error (const Source &src, const char *key, GError **error, const char *format, ...)
{
  va_list args;
  char *message;
  int line = key_line (src, key);

  va_start (args, format);
  message = g_strdup_vprintf (format, args);
  va_end (args);
  if (line > 0)
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s:%d: %s", src.path, line, message);
  else
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE, "%s: %s", src.path, message);
  g_free (message);
}

/* Reads the matrix at @key as CV_64F, one channel. FALSE with an error naming the field when it
 * is absent or is not a matrix. */
static gboolean
read_matrix (const cv::FileStorage &fs, const Source &src, const char *key, cv::Mat &out,
    GError **error)
{
  cv::FileNode node = fs[key];
  cv::Mat m;

  if (node.isNone ()) {
    field_error (src, key, error, "missing %s", key);
    return FALSE;
  }
  /* OpenCV allocates the rows × cols a file declares before it reads the data: check them
   * first (a calibration matrix is at most 3×3 or 14 coefficients). */
  if (node.isMap ()) {
    cv::FileNode rows = node["rows"], cols = node["cols"], data = node["data"];
    if (!rows.isInt () || !cols.isInt () || (int) rows < 0 || (int) rows > MAX_MATRIX_SIDE
        || (int) cols < 0 || (int) cols > MAX_MATRIX_SIDE) {
      field_error (src, key, error, "%s: rows and cols must be integers 0 .. %d", key,
          MAX_MATRIX_SIDE);
      return FALSE;
    }
    /* (dt "2d", "3d", … has that many numbers per element: refused below as not a matrix.) */
    size_t cells = (size_t) ((int) rows * (int) cols);
    if (cells > 0 && (!data.isSeq () || data.size () % cells != 0 || data.size () / cells > 4
            || data.size () == 0)) {
      field_error (src, key, error, "%s: data must hold rows × cols = %d numbers", key,
          (int) cells);
      return FALSE;
    }
  }
  try {
    node >> m;
  } catch (const cv::Exception &e) {
    field_error (src, key, error, "%s is not a matrix (%s)", key, e.err.c_str ());
    return FALSE;
  }
  if (m.channels () != 1) {
    field_error (src, key, error, "%s is not a matrix", key);
    return FALSE;
  }
  m.convertTo (out, CV_64F);
  for (int r = 0; r < out.rows; r++)
    for (int c = 0; c < out.cols; c++)
      if (!std::isfinite (out.at<double> (r, c))) {
        field_error (src, key, error, "%s has a non-finite entry", key);
        return FALSE;
      }
  return TRUE;
}

/* Reads the image dimension at @key: a positive integer up to TP_CAMERA_MAX_SIZE_PX. */
static gboolean
read_dimension (const cv::FileStorage &fs, const Source &src, const char *key, int *out,
    GError **error)
{
  cv::FileNode node = fs[key];

  if (node.isNone ()) {
    field_error (src, key, error, "missing %s", key);
    return FALSE;
  }
  if (!node.isInt () || (int) node <= 0) {
    field_error (src, key, error, "%s must be a positive integer", key);
    return FALSE;
  }
  if ((int) node > TP_CAMERA_MAX_SIZE_PX) {
    field_error (src, key, error, "%s %d px is more than any sensor has (at most %d)", key,
        (int) node, TP_CAMERA_MAX_SIZE_PX);
    return FALSE;
  }
  *out = (int) node;
  return TRUE;
}

/* Checks the intrinsics against the TP_CAMERA_* limits: what no real camera and lens have. */
static gboolean
check_plausible (const Source &src, const TpCamera *cam, GError **error)
{
  static const char *const names[TP_CAMERA_MAX_DIST] = {
    "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y",
  };
  double fx = cam->K[0], fy = cam->K[4], cx = cam->K[2], cy = cam->K[5];

  for (double f : { fx, fy })
    if (f < TP_CAMERA_MIN_FOCAL_PX || f > TP_CAMERA_MAX_FOCAL_PX) {
      field_error (src, "camera_matrix", error, "camera_matrix %s = %g px is outside %g .. %g px",
          f == fx ? "fx" : "fy", f, TP_CAMERA_MIN_FOCAL_PX, TP_CAMERA_MAX_FOCAL_PX);
      return FALSE;
    }
  if (fx / fy > TP_CAMERA_MAX_ASPECT || fy / fx > TP_CAMERA_MAX_ASPECT) {
    field_error (src, "camera_matrix", error,
        "camera_matrix fx = %g and fy = %g px differ by more than a factor %g", fx, fy,
        TP_CAMERA_MAX_ASPECT);
    return FALSE;
  }
  /* A principal point more than an image away from the sensor is a swapped or mistyped field. */
  if (cx < -TP_CAMERA_MAX_CENTRE_OFFSET * cam->width
      || cx > (1 + TP_CAMERA_MAX_CENTRE_OFFSET) * cam->width
      || cy < -TP_CAMERA_MAX_CENTRE_OFFSET * cam->height
      || cy > (1 + TP_CAMERA_MAX_CENTRE_OFFSET) * cam->height) {
    field_error (src, "camera_matrix", error,
        "camera_matrix principal point (%g, %g) px is more than an image away from the "
        "%dx%d image", cx, cy, cam->width, cam->height);
    return FALSE;
  }
  for (int i = 0; i < cam->n_dist; i++) {
    double limit = i >= 12 ? TP_CAMERA_MAX_TILT_RAD : TP_CAMERA_MAX_COEFFICIENT;
    if (fabs (cam->dist[i]) > limit) {
      field_error (src, "distortion_coefficients", error,
          "distortion_coefficients %s = %g is beyond ±%g%s", names[i], cam->dist[i], limit,
          i >= 12 ? " rad (45 degrees)" : "");
      return FALSE;
    }
  }
  return TRUE;
}

/* Fills @cam from an open storage; @cam is only written on success. */
static gboolean
read_camera (const cv::FileStorage &fs, const Source &src, TpCamera *cam, GError **error)
{
  TpCamera result = { };
  cv::Mat K, D;
  gboolean n_dist_allowed = FALSE;

  if (!read_matrix (fs, src, "camera_matrix", K, error))
    return FALSE;
  if (K.rows != 3 || K.cols != 3) {
    field_error (src, "camera_matrix", error, "camera_matrix must be 3x3");
    return FALSE;
  }
  for (int i = 0; i < 9; i++)
    result.K[i] = K.at<double> (i / 3, i % 3);
  /* OpenCV's projection ignores skew; refuse it rather than silently drop it. */
  if (result.K[1] != 0.0 || result.K[3] != 0.0 || result.K[6] != 0.0 || result.K[7] != 0.0
      || result.K[8] != 1.0) {
    field_error (src, "camera_matrix", error,
        "camera_matrix must be [fx 0 cx; 0 fy cy; 0 0 1] (no skew)");
    return FALSE;
  }
  if (!(result.K[0] > 0.0) || !(result.K[4] > 0.0)) {
    field_error (src, "camera_matrix", error, "camera_matrix fx and fy must be positive");
    return FALSE;
  }

  if (!read_matrix (fs, src, "distortion_coefficients", D, error))
    return FALSE;
  for (int n : allowed_n_dist)
    n_dist_allowed |= (int) D.total () == n;
  if ((D.rows > 1 && D.cols > 1) || !n_dist_allowed) {
    field_error (src, "distortion_coefficients", error,
        "distortion_coefficients must be 1xN or Nx1 with N = 0, 4, 5, 8, 12 or 14 "
        "(got %dx%d)", D.rows, D.cols);
    return FALSE;
  }
  result.n_dist = (int) D.total ();
  for (int i = 0; i < result.n_dist; i++)
    result.dist[i] = D.at<double> (i);

  if (!read_dimension (fs, src, "image_width", &result.width, error)
      || !read_dimension (fs, src, "image_height", &result.height, error)
      || !check_plausible (src, &result, error))
    return FALSE;

  *cam = result;
  return TRUE;
}

/* OpenCV's YAML parser has inputs it never returns from (tests/fuzz/regressions/fuzz-camera:
 * "%YAML:1.\n t:2\na---\n " and others that mix block items and mappings spin forever in
 * FileStorage's constructor). Calibration files are regular, so YAML is held to their shape
 * first (comments and trailing blanks dropped, blank lines skipped):
 *   - the first line is the %YAML directive; "---" and "..." may follow on their own;
 *   - every other line is "KEY:" or "KEY: VALUE" with an identifier KEY, VALUE a number, a word,
 *     a "string" closed on the line, a !!tag, or a flow sequence "[ ... ]", which may go on over
 *     the next lines (numbers and commas) until its "]";
 *   - a line ending in "KEY:" or "KEY: !!tag" opens a mapping: the next line is indented more;
 *     every other line is indented like one of the mappings it is in.
 * Block sequences ("- item") and flow mappings do not occur in calibration files and are
 * refused. Other formats pass unchanged. FALSE with an error naming the line. */
/* Scans a flow sequence of numbers from @line[@k] on, counting its brackets in @brackets:
 * NULL, or why the line is not one. */
static const char *
scan_flow_sequence (const std::string &line, size_t k, int *brackets)
{
  for (; k < line.size (); k++) {
    if (line[k] == '[')
      (*brackets)++;
    else if (line[k] == ']' && --(*brackets) < 0)
      return "unbalanced ']'";
    else if (line[k] != ']' && strchr ("0123456789+-.eE, \t", line[k]) == NULL)
      return "a matrix's data with something else than numbers";
  }
  return NULL;
}

static gboolean
check_yaml_lines (const char *path, const char *text, gsize length, GError **error)
{
  std::vector<size_t> levels;   /* indentation of the open mappings, innermost last */
  gboolean opener = FALSE;      /* the previous line opened a mapping */
  int line_no = 0, brackets = 0;
  const char *p = text, *end = text + length, *why = NULL;

  if (length < 5 || memcmp (text, "%YAML", 5) != 0)
    return TRUE;
  levels.push_back (0);
  while (p < end && why == NULL) {
    const char *eol = (const char *) memchr (p, '\n', (size_t) (end - p));
    std::string line (p, eol ? (size_t) (eol - p) : (size_t) (end - p));
    size_t i = 0, n, k;

    p = eol ? eol + 1 : end;
    line_no++;
    if (line_no == 1)
      continue;   /* the %YAML directive */
    /* A comment starts at a '#' at the start or after a blank, outside a string. */
    for (size_t c = 0, in_string = 0; c < line.size (); c++) {
      if (line[c] == '"')
        in_string = !in_string;
      if (!in_string && line[c] == '#' && (c == 0 || line[c - 1] == ' ' || line[c - 1] == '\t')) {
        line.resize (c);
        break;
      }
    }
    while (!line.empty () && (line.back () == ' ' || line.back () == '\t' || line.back () == '\r'))
      line.pop_back ();
    while (i < line.size () && line[i] == ' ')
      i++;
    n = line.size ();
    if (i == n)
      continue;
    if (brackets > 0) {
      /* A flow sequence going on: numbers, commas, its end. */
      why = scan_flow_sequence (line, i, &brackets);
      continue;
    }
    if (line.compare (i, std::string::npos, "---") == 0
        || line.compare (i, std::string::npos, "...") == 0) {
      if (levels.size () > 1 || i > 0)
        why = "a document marker inside a mapping";
      continue;
    }
    /* Indentation: deeper after an opener, else one of the open mappings'. */
    if (opener) {
      if (i <= levels.back ()) {
        why = "a mapping opened by the line before has no indented entry";
        break;
      }
      levels.push_back (i);
    } else {
      while (levels.size () > 1 && levels.back () > i)
        levels.pop_back ();
      if (levels.back () != i) {
        why = "inconsistent indentation";
        break;
      }
    }
    opener = FALSE;
    if (!(g_ascii_isalpha (line[i]) || line[i] == '_')) {
      why = line[i] == '-' ? "a block sequence (\"- item\"), which calibration files do not have"
          : "not \"KEY: VALUE\"";
      break;
    }
    for (k = i; k < n && (g_ascii_isalnum (line[k]) || line[k] == '_' || line[k] == '-'); k++)
      ;
    if (k == n || line[k] != ':' || (k + 1 < n && line[k + 1] != ' ')) {
      why = "not \"KEY: VALUE\"";
      break;
    }
    for (k++; k < n && line[k] == ' '; k++)
      ;
    if (k == n)
      opener = TRUE;
    else if (line[k] == '!' && k + 1 < n && line[k + 1] == '!') {
      for (k += 2; k < n && (g_ascii_isalnum (line[k]) || line[k] == '-' || line[k] == '_'); k++)
        ;
      if (k != n)
        why = "a !!tag followed by a value";
      opener = TRUE;
    } else if (line[k] == '"') {
      size_t close = line.find ('"', k + 1);
      if (close == std::string::npos || close + 1 != n)
        why = "an unterminated string";
    } else if (line[k] == '[') {
      why = scan_flow_sequence (line, k, &brackets);
    } else {
      for (; k < n && (g_ascii_isalnum (line[k]) || strchr ("+-._", line[k]) != NULL); k++)
        ;
      if (k != n)
        why = "a value that is not a number, a word, a \"string\" or [ numbers ]";
    }
  }
  if (why == NULL && brackets > 0)
    why = "a '[' never closed";
  if (why == NULL && opener)
    why = "a mapping opened by the last line has no entry";
  if (why == NULL)
    return TRUE;
  g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE,
      "%s:%d: not an OpenCV YAML calibration file: %s", path, line_no, why);
  return FALSE;
}

/* OpenCV's XML parser reads past the end of some truncated files (tests/fuzz/regressions/
 * fuzz-camera: "<?xml version=" is a NULL read in FileStorage's constructor), so XML must be
 * well-formed first: GLib's GMarkup, which is strict, checks it and names the line. */
static gboolean
check_xml (const char *path, const char *text, gsize length, GError **error)
{
  GMarkupParser parser = { };
  GMarkupParseContext *ctx;
  GError *local = NULL;
  gsize i = 0;
  gboolean ok;

  while (i < length && g_ascii_isspace (text[i]))
    i++;
  if (i == length || text[i] != '<')
    return TRUE;
  ctx = g_markup_parse_context_new (&parser, (GMarkupParseFlags) 0, NULL, NULL);
  ok = g_markup_parse_context_parse (ctx, text, (gssize) length, &local)
      && g_markup_parse_context_end_parse (ctx, &local);
  if (!ok) {
    int line = 0, column = 0;
    g_markup_parse_context_get_position (ctx, &line, &column);
    g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE,
        "%s:%d: not well-formed XML (%s)", path, MAX (line, 1), local->message);
    g_error_free (local);
  }
  g_markup_parse_context_free (ctx);
  return ok;
}

/* JSON, likewise, must at least close what it opens: braces and brackets outside strings
 * balanced and every string terminated, before OpenCV's parser sees it. */
static gboolean
check_json (const char *path, const char *text, gsize length, GError **error)
{
  std::string open;
  gboolean in_string = FALSE;
  int line = 1;
  gsize i = 0;

  while (i < length && g_ascii_isspace (text[i]))
    i++;
  if (i == length || text[i] != '{')
    return TRUE;
  for (; i < length; i++) {
    char c = text[i];
    if (c == '\n')
      line++;
    if (in_string) {
      if (c == '\\')
        i++;
      else if (c == '"')
        in_string = FALSE;
      else if (c == '\n')
        break;
      continue;
    }
    if (c == '"')
      in_string = TRUE;
    else if (c == '{' || c == '[')
      open.push_back (c == '{' ? '}' : ']');
    else if (c == '}' || c == ']') {
      if (open.empty () || open.back () != c)
        break;
      open.pop_back ();
    }
  }
  if (i == length && !in_string && open.empty ())
    return TRUE;
  g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE,
      "%s:%d: not a complete JSON object (%s)", path, line,
      in_string ? "unterminated string" : open.empty () ? "unbalanced bracket"
      : "unclosed brace or bracket");
  return FALSE;
}

gboolean
tp_camera_load (const char *path, TpCamera *cam, GError **error)
{
  return tp_cxx_guard (path, error, [&] () -> gboolean {
    GError *file_error = NULL;
    char *contents = NULL;
    int line, column;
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
    /* FileStorage would stop at a NUL and read only what comes before it. */
    if (!tp_text_has_no_nul (contents, length, &line, &column)) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE,
          "%s:%d: NUL byte at column %d: not a text file", path, line, column);
      g_free (contents);
      return FALSE;
    }
    if (!check_yaml_lines (path, contents, length, error)
        || !check_xml (path, contents, length, error) || !check_json (path, contents, length, error)) {
      g_free (contents);
      return FALSE;
    }
    try {
      Source src = { path, contents, length };
      cv::FileStorage fs (std::string (contents, length),
          cv::FileStorage::READ | cv::FileStorage::MEMORY);
      if (!fs.isOpened () || !fs.root ().isMap ())
        g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE,
            "%s: not an OpenCV calibration file (YAML, XML or JSON)", path);
      else
        ok = read_camera (fs, src, cam, error);
    } catch (const cv::Exception &e) {
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE,
          "%s: not an OpenCV calibration file (%s); YAML files must start with %%YAML:1.0",
          path, e.err.c_str ());
    } catch (const std::exception &e) {
      /* OpenCV's parsers also throw std::length_error and the like on some inputs. */
      g_set_error (error, TAGPOSE_ERROR, TAGPOSE_ERROR_PARSE,
          "%s: not an OpenCV calibration file (%s)", path, e.what ());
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
