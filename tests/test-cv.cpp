// SPDX-License-Identifier: LGPL-2.1-or-later
/* test-cv.cpp — libtagpose-cv (tagpose.hpp) against the elements.
 *
 * Frames of a 3×3 tag36h11 array are rendered (tp_render, 480×400 px, a lens with distortion,
 * sensor noise) and run through
 *   appsrc ! apriltagdetect ! pnp tag-lut=… camera=… solver=S mode=M ! madfuse ! appsink
 * for every solver in both modes (and with madfuse's weighting, rejection and moving average
 * changed); the C++ layer on the same cv::Mats must give bit for bit the same corners, per-tag
 * poses, joint and fused poses, counts and inlier flags. The LUT given to both lacks one of
 * the rendered tags, so ids not in the array are exercised too. Then: a ROI of a bigger Mat
 * gives the corners of its contiguous copy exactly and the whole Mat's shifted by the ROI
 * offset; rvec/tvec, cameraMatrix and distCoeffs reproject through cv::projectPoints to the
 * pose's RMS; the defaults are the elements'; errors come as tagpose::Error with libtagpose's
 * own messages; Mats of other types are refused naming the type.
 * A plain C++ test: each case throws on its first failure, main() reports every case.
 */
#include <tagpose/tagpose.hpp>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/calib3d.hpp>

#include <gst/gst.h>
#include <tagpose/tagpose.h>
#include <tagpose/tagpose-sim.h>
#include <tagpose-meta.h>
#include "tp-test-util.h"   // TP_TEST_HANG_GUARD_S

namespace {

/* ---- The harness ---- */

struct Failure : std::runtime_error {
  using std::runtime_error::runtime_error;
};

#define CHECK(cond) do { \
    if (!(cond)) \
      fail (__FILE__, __LINE__, "CHECK (" #cond ")"); \
  } while (0)
/* A check that says which frame, tag or field it was about. */
#define CHECK_AT(cond, where) do { \
    if (!(cond)) \
      fail (__FILE__, __LINE__, std::string ("CHECK (" #cond ") at ") + (where)); \
  } while (0)

[[noreturn]] void
fail (const char *file, int line, const std::string &what)
{
  throw Failure (std::string (file) + ":" + std::to_string (line) + ": " + what);
}

/* The same double, NaN included: the C++ layer must not change a bit. */
bool
same (double a, double b)
{
  return a == b || (std::isnan (a) && std::isnan (b));
}

bool
same_pose (const TpPose &a, const tagpose::Pose &b)
{
  for (int i = 0; i < 9; i++)
    if (!same (a.R[i], b.R.val[i]))
      return false;
  return same (a.t[0], b.t[0]) && same (a.t[1], b.t[1]) && same (a.t[2], b.t[2]);
}

/* The same covariance, entry for entry (the elements' meta against the C++ pose). */
static bool
same_cov (gboolean has_a, const double a[TP_COV_SIZE], const tagpose::Pose &b)
{
  if (bool (has_a) != b.has_cov)
    return false;
  for (int i = 0; has_a && i < TP_COV_SIZE; i++)
    if (!same (a[i], b.cov.val[i]))
      return false;
  return true;
}

/* ---- The scene ---- */

constexpr int W = 480, H = 400;
constexpr int N_FRAMES = 3;
constexpr int MISSING_ID = 4;    // rendered, not in the LUT the solves get
constexpr int MOVED_ID = 6;      // in moved_lut_path MOVED_MM off where it was rendered
constexpr double MOVED_MM = 0.004;

struct Scene {
  std::string dir, lut_path, moved_lut_path, camera_path;
  std::vector<cv::Mat> frames;   // CV_8UC1, continuous
  TpCamera cam;
};

Scene scene;

void
make_scene ()
{
  GError *error = NULL;
  char *dir = g_dir_make_tmp ("test-cv-XXXXXX", &error);
  CHECK (dir != NULL);
  scene.dir = dir;
  g_free (dir);
  scene.lut_path = scene.dir + "/array.lut";
  scene.moved_lut_path = scene.dir + "/moved.lut";
  scene.camera_path = scene.dir + "/camera.yml";

  /* A lens with distortion, so that both the corner fit and the solves use it. */
  tp_camera_init_pinhole (&scene.cam, W, H, 2500, 2500, 242.5, 197.5);
  const double dist[5] = { -0.08, 0.3, 1e-4, -2e-4, 0 };
  std::memcpy (scene.cam.dist, dist, sizeof dist);
  scene.cam.n_dist = 5;
  CHECK (tp_camera_save (&scene.cam, scene.camera_path.c_str (), &error));

  /* The rendered array: 3×3 tags of 2.4 mm, 1.3 mm apart (the H-811's). The solved one: the
   * same without MISSING_ID, with unequal weights (for weighting lut); and that with MOVED_ID
   * moved, a tag for the joint solve's rejection. */
  TpLut *full = tp_lut_new_grid ("tag36h11", "mm", 3, 3, 2.4, 1.3, 0, &error);
  CHECK (full != NULL);
  for (int moved = 0; moved < 2; moved++) {
    TpLut *lut = tp_lut_new ("tag36h11", "mm", &error);
    CHECK (lut != NULL);
    for (guint i = 0; i < tp_lut_size (full); i++) {
      const TpLutTag *t = tp_lut_get (full, i);
      TpPose where = t->tag_in_array;
      if (moved && t->id == MOVED_ID)
        where.t[0] += MOVED_MM;
      if (t->id != MISSING_ID)
        CHECK (tp_lut_add_tag (lut, t->id, t->size, &where, 1.0 + 0.25 * t->id, &error));
    }
    CHECK (tp_lut_save (lut, (moved ? scene.moved_lut_path : scene.lut_path).c_str (), &error));
    tp_lut_free (lut);
  }

  TpRenderParams rp;
  tp_render_params_init (&rp);
  rp.noise_sigma = 2.0;
  GRand *rng = g_rand_new_with_seed (20240613);
  for (int i = 0; i < N_FRAMES; i++) {
    TpPose pose;
    tp_pose_from_xyz_euler_deg (g_rand_double_range (rng, -0.5, 0.5),
        g_rand_double_range (rng, -0.5, 0.5), 85 + g_rand_double_range (rng, -1, 1),
        g_rand_double_range (rng, -4, 4), g_rand_double_range (rng, -4, 4),
        g_rand_double_range (rng, -10, 10), &pose);
    cv::Mat img (H, W, CV_8UC1);
    rp.seed = 100 + i;
    CHECK (tp_render (full, &scene.cam, &pose, &rp, img.data, int (img.step[0]), &error));
    scene.frames.push_back (img);
  }
  g_rand_free (rng);
  tp_lut_free (full);
}

/* ---- The elements ---- */

/* What the pipeline attached to one frame (copies of its metas). */
struct ElementFrame {
  std::vector<TagposeTag> tags;
  TagposePoseMeta pose;                  // tag_poses points into @tag_poses
  std::vector<TagposeTagPose> tag_poses;
};

/* Runs the frames through apriltagdetect ! pnp tag-lut=@lut_path @pnp_props ! madfuse
 * @madfuse_props. */
std::vector<ElementFrame>
run_elements (const std::string &lut_path, const std::string &pnp_props,
    const std::string &madfuse_props)
{
  std::ostringstream desc;
  desc << "appsrc name=src format=time max-bytes=0 caps=video/x-raw,format=GRAY8,width=" << W
       << ",height=" << H << ",framerate=10/1 ! apriltagdetect ! pnp tag-lut=\""
       << lut_path << "\" camera=\"" << scene.camera_path << "\" " << pnp_props
       << " ! madfuse " << madfuse_props << " ! appsink name=sink sync=false";
  GError *error = NULL;
  GstElement *pipe = gst_parse_launch (desc.str ().c_str (), &error);
  CHECK_AT (pipe != NULL && error == NULL, error ? error->message : desc.str ());
  GstElement *src = gst_bin_get_by_name (GST_BIN (pipe), "src");
  GstElement *sink = gst_bin_get_by_name (GST_BIN (pipe), "sink");
  GstBus *bus = gst_element_get_bus (pipe);
  std::vector<ElementFrame> out;
  std::string problem;
  /* The one warning the LUT without MISSING_ID must bring, once. */
  const std::string expected = "Detected tag ids not in the tag LUT " + lut_path + ": "
      + std::to_string (MISSING_ID) + " (1 detection so far)";
  int n_expected = 0;

  CHECK (gst_element_set_state (pipe, GST_STATE_PLAYING) != GST_STATE_CHANGE_FAILURE);
  for (int i = 0; i < N_FRAMES; i++) {
    const cv::Mat &f = scene.frames[i];
    GstBuffer *buf = gst_buffer_new_memdup (f.data, f.total ());
    GstFlowReturn ret;
    GST_BUFFER_PTS (buf) = i * GST_SECOND / 10;
    GST_BUFFER_DURATION (buf) = GST_SECOND / 10;
    g_signal_emit_by_name (src, "push-buffer", buf, &ret);
    gst_buffer_unref (buf);
    CHECK (ret == GST_FLOW_OK);
  }
  /* Polls the sink and the bus in turn, so that an error ends the wait; the bound only stops a
   * hung pipeline. */
  for (gint64 waited = 0; int (out.size ()) < N_FRAMES && problem.empty ()
       && waited < TP_TEST_HANG_GUARD_S; waited++) {
    GstSample *sample = NULL;
    g_signal_emit_by_name (sink, "try-pull-sample", GST_SECOND, &sample);
    if (sample != NULL) {
      GstBuffer *b = gst_sample_get_buffer (sample);
      const TagposeDetectionMeta *dm = gst_buffer_get_tagpose_detection_meta (b);
      const TagposePoseMeta *pm = gst_buffer_get_tagpose_pose_meta (b);
      CHECK (dm != NULL && pm != NULL && pm->fused_done);
      ElementFrame ef;
      ef.tags.assign (dm->tags, dm->tags + dm->n_tags);
      ef.pose = *pm;
      ef.tag_poses.assign (pm->tag_poses, pm->tag_poses + pm->n_tag_poses);
      ef.pose.tag_poses = NULL;
      out.push_back (ef);
      gst_sample_unref (sample);
    }
    while (GstMessage *msg = gst_bus_pop_filtered (bus, GstMessageType (GST_MESSAGE_ERROR
                | GST_MESSAGE_WARNING))) {
      GError *e = NULL;
      if (GST_MESSAGE_TYPE (msg) == GST_MESSAGE_ERROR)
        gst_message_parse_error (msg, &e, NULL);
      else
        gst_message_parse_warning (msg, &e, NULL);
      if (GST_MESSAGE_TYPE (msg) == GST_MESSAGE_WARNING
          && std::string (e->message).rfind (expected, 0) == 0)
        n_expected++;
      else
        problem += std::string (problem.empty () ? "" : "; ") + e->message;
      g_error_free (e);
      gst_message_unref (msg);
    }
  }
  gst_element_set_state (pipe, GST_STATE_NULL);
  gst_object_unref (bus);
  gst_object_unref (sink);
  gst_object_unref (src);
  gst_object_unref (pipe);
  CHECK_AT (problem.empty (), "the pipeline posted: " + problem);
  CHECK_AT (n_expected == 1, "warnings \"" + expected + "\": " + std::to_string (n_expected));
  CHECK_AT (int (out.size ()) == N_FRAMES, "frames out of the pipeline: " + std::to_string (out.size ()));
  return out;
}

/* ---- Equality with the elements ---- */

void
check_tags_equal (const std::vector<TagposeTag> &want, const std::vector<tagpose::Tag> &got,
    const std::string &where)
{
  CHECK_AT (want.size () == got.size (), where);
  for (std::size_t i = 0; i < want.size (); i++) {
    const TagposeTag &w = want[i];
    const tagpose::Tag &g = got[i];
    std::string at = where + ", tag " + std::to_string (w.id);
    CHECK_AT (w.id == g.id && w.hamming == g.hamming, at);
    for (int c = 0; c < 4; c++)
      CHECK_AT (same (w.corners[c][0], g.corners[c].x) && same (w.corners[c][1], g.corners[c].y),
          at + ", corner " + std::to_string (c));
    CHECK_AT (same (w.center[0], g.center.x) && same (w.center[1], g.center.y), at);
    CHECK_AT (w.decision_margin == float (g.margin) && double (w.decision_margin) == g.margin, at);
    CHECK_AT (same (w.bloom_px, g.bloom_px), at);
    CHECK_AT (double (w.saturated_fraction) == g.saturated_fraction, at);
    CHECK_AT (bool (w.refined) == g.refined, at);
    CHECK_AT (bool (w.tracked) == g.tracked, at);
  }
}

/* One configuration: the element properties and the same settings for the C++ layer. */
struct Config {
  std::string name;
  std::string pnp_props, madfuse_props;
  bool moved_lut = false;   // solve with scene.moved_lut_path
  tagpose::EstimateParams params;
  int window;
};

void
check_config (const Config &cfg)
{
  const std::string &lut_path = cfg.moved_lut ? scene.moved_lut_path : scene.lut_path;
  std::vector<ElementFrame> el = run_elements (lut_path, cfg.pnp_props, cfg.madfuse_props);
  tagpose::Camera cam = tagpose::Camera::load (scene.camera_path);
  tagpose::Array array = tagpose::Array::load (lut_path);
  tagpose::Detector::Params dp;
  dp.camera = cam;   // pnp's camera, which apriltagdetect takes from it
  tagpose::Detector det (dp);
  tagpose::MovingAverage average (cfg.window);
  int n_tag_poses = 0, n_outliers = 0, n_valid = 0, n_joint_rejected = 0;

  for (int i = 0; i < N_FRAMES; i++) {
    std::string where = cfg.name + ", frame " + std::to_string (i);
    const ElementFrame &e = el[i];
    std::vector<tagpose::Tag> tags = det.detect (scene.frames[i]);
    /* The scene is made to show all 9 tags whole. */
    CHECK_AT (tags.size () == 9, where);
    check_tags_equal (e.tags, tags, where);

    tagpose::Estimate est = tagpose::estimate (tags, array, cam, cfg.params);
    CHECK_AT (est.unknown_ids == std::vector<int> { MISSING_ID }, where);
    CHECK_AT (e.pose.n_unknown == est.unknown_ids.size (), where);
    CHECK_AT (e.pose.unit_in_mm == est.unit_in_mm, where);
    if (cfg.params.mode == tagpose::Mode::PerTag) {
      CHECK_AT (e.pose.n_failed == est.failures.size (), where);
      CHECK_AT (e.tag_poses.size () == est.tags.size (), where);
      for (std::size_t k = 0; k < e.tag_poses.size (); k++) {
        const TagposeTagPose &w = e.tag_poses[k];
        const tagpose::TagPose &g = est.tags[k];
        std::string at = where + ", tag pose " + std::to_string (w.tag_id);
        CHECK_AT (w.tag_id == g.id, at);
        CHECK_AT (same_pose (w.array_in_camera, g.array_in_camera), at);
        CHECK_AT (g.array_in_camera.valid () && g.tag_in_camera.valid (), at);
        CHECK_AT (same (w.rms_px, g.array_in_camera.rms_px), at);
        CHECK_AT (same (w.ambiguity, g.ambiguity), at);
        CHECK_AT (same (w.center[0], g.center.x) && same (w.center[1], g.center.y), at);
        CHECK_AT (same (w.weight, g.weight), at);
        CHECK_AT (bool (w.inlier) == g.inlier, at);
        CHECK_AT (w.has_cov && same_cov (w.has_cov, w.cov, g.array_in_camera), at);
        for (int k6 = 0; k6 < 6; k6++)
          CHECK_AT (same (w.cov_shared[k6], g.cov_shared[k6]), at);
        n_outliers += !g.inlier;
      }
      n_tag_poses += int (est.tags.size ());
    } else {
      CHECK_AT (est.tags.empty (), where);
      CHECK_AT (bool (e.pose.joint_valid) == est.pose.valid (), where);
      CHECK_AT (est.pose.valid (), where);
      CHECK_AT (same_pose (e.pose.joint, est.pose), where);
      CHECK_AT (e.pose.joint_has_cov && same_cov (e.pose.joint_has_cov, e.pose.joint_cov,
              est.pose), where);
      CHECK_AT (same (e.pose.joint_rms_px, est.pose.rms_px), where);
      CHECK_AT (e.pose.joint_n_used == unsigned (est.pose.n_used), where);
      CHECK_AT (e.pose.joint_n_rejected == unsigned (est.pose.n_rejected), where);
      CHECK_AT (est.rejected_ids.size () == unsigned (est.pose.n_rejected), where);
      n_joint_rejected += est.pose.n_rejected;
    }
    /* madfuse's output: the fused (per tag) or passed-on (joint) pose, moving average included. */
    tagpose::Pose pose = average.push (est.pose);
    CHECK_AT (bool (e.pose.fused_valid) == pose.valid (), where);
    CHECK_AT (pose.valid () || pose.n_used < cfg.params.fusion.min_tags, where);
    n_valid += pose.valid ();
    CHECK_AT (same_pose (e.pose.fused, pose), where);
    CHECK_AT (same_cov (e.pose.fused_has_cov, e.pose.fused_cov, pose), where);
    CHECK_AT (!pose.valid () || pose.has_cov, where);
    CHECK_AT (same (e.pose.fused_rms_px, pose.rms_px), where);
    CHECK_AT (e.pose.fused_n_used == unsigned (pose.n_used), where);
    CHECK_AT (e.pose.fused_n_rejected == unsigned (pose.n_rejected), where);
  }
  std::printf ("  %s: %d frames equal, %d with a pose", cfg.name.c_str (), N_FRAMES, n_valid);
  if (cfg.params.mode == tagpose::Mode::PerTag)
    std::printf ("; %d per-tag poses, %d outliers", n_tag_poses, n_outliers);
  else
    std::printf ("; %d tags rejected", n_joint_rejected);
  std::printf ("\n");
  /* reject-px below MOVED_ID's misfit: the joint solve's rejection is compared too. */
  if (cfg.params.mode == tagpose::Mode::Joint && cfg.params.reject_px < 0.1)
    CHECK_AT (n_joint_rejected > 0, cfg.name);
  /* Every configuration gives poses, but min-tags some frames but not all. */
  if (cfg.params.fusion.min_tags > 1)
    CHECK_AT (n_valid > 0 && n_valid < N_FRAMES, cfg.name);
  else
    CHECK_AT (n_valid == N_FRAMES, cfg.name);
}

void
test_equal_to_elements ()
{
  std::vector<Config> configs;
  for (int s = 0; s < tp_solver_count (); s++)
    for (tagpose::Mode mode : { tagpose::Mode::PerTag, tagpose::Mode::Joint }) {
      Config c;
      c.params.solver = tagpose::Solver (s);
      c.params.mode = mode;
      c.pnp_props = std::string ("solver=") + tagpose::solverName (c.params.solver) + " mode="
          + (mode == tagpose::Mode::Joint ? "joint" : "per-tag");
      c.window = 1;
      c.name = std::string (tagpose::solverName (c.params.solver))
          + (mode == tagpose::Mode::Joint ? " joint" : " per-tag");
      configs.push_back (c);
    }
  /* The fusion's and joint rejection's settings, and the moving average. */
  Config c;
  c.params.solver = tagpose::Solver::SqPnP;
  c.params.fusion.weighting = tagpose::Weighting::Center;
  c.params.fusion.mad_threshold = 2.0;   // at 1, with 6 components, a frame can lose every tag
  c.params.fusion.center_m = -2.0;
  c.pnp_props = "solver=sqpnp";
  c.madfuse_props = "weighting=center mad-threshold=2 center-m=-2 window=2";
  c.window = 2;
  c.name = "sqpnp per-tag, weighting center, mad-threshold 2, window 2";
  configs.push_back (c);
  c = Config ();
  c.params.solver = tagpose::Solver::IPPE;
  c.params.fusion.weighting = tagpose::Weighting::Lut;
  c.params.fusion.min_tags = 7;   // some frames have 7 inliers of the 8 known tags, some fewer
  c.pnp_props = "solver=ippe";
  c.madfuse_props = "weighting=lut min-tags=7";
  c.window = 1;
  c.name = "ippe per-tag, weighting lut, min-tags 7";
  configs.push_back (c);
  c = Config ();
  c.params.solver = tagpose::Solver::Iterative;
  c.params.mode = tagpose::Mode::Joint;
  c.params.reject_px = 0.05;
  c.params.max_rms_px = 5;
  c.pnp_props = "solver=iterative mode=joint reject-px=0.05 max-rms-px=5";
  c.madfuse_props = "window=3";
  c.window = 3;
  c.moved_lut = true;
  c.name = "iterative joint, reject-px 0.05, max-rms-px 5, window 3, tag 6 moved 4 um";
  configs.push_back (c);

  for (const Config &cfg : configs)
    check_config (cfg);
}

/* ---- ROI ---- */

/* 16-bit Mats (CV_16UC1): a frame widened to 16 bits (×257) gives the 8-bit frame's tags to
 * rounding, with bit_depth 16 and with the automatic 0; a 12-bit one (×16 + 8, bit_depth 12)
 * nearly so; and a ROI of it the corners shifted by its offset. */
void
test_16bit ()
{
  tagpose::Detector::Params p12, p0;
  p12.bit_depth = 12;
  p0.bit_depth = 0;
  tagpose::Detector det8, det16, det12 (p12), det_auto (p0);
  cv::Mat wide, wide12;
  double worst = 0, worst12 = 0, worst_auto = 0;

  scene.frames[0].convertTo (wide, CV_16U, 257.0);
  scene.frames[0].convertTo (wide12, CV_16U, 16.0, 8.0);
  std::vector<tagpose::Tag> a = det8.detect (scene.frames[0]), b = det16.detect (wide);
  std::vector<tagpose::Tag> c = det12.detect (wide12), d = det_auto.detect (wide);
  CHECK (a.size () == 9 && b.size () == a.size () && c.size () == a.size ()
      && d.size () == a.size ());
  for (std::size_t i = 0; i < a.size () && i < b.size () && i < c.size () && i < d.size (); i++) {
    CHECK (a[i].id == b[i].id && a[i].id == c[i].id && a[i].id == d[i].id);
    CHECK (b[i].refined == a[i].refined && c[i].refined == a[i].refined);
    for (int k = 0; k < 4; k++) {
      worst = std::max (worst, cv::norm (a[i].corners[k] - b[i].corners[k]));
      worst12 = std::max (worst12, cv::norm (a[i].corners[k] - c[i].corners[k]));
      worst_auto = std::max (worst_auto, cv::norm (b[i].corners[k] - d[i].corners[k]));
    }
  }
  std::printf ("  16-bit (x257): corners %.2g px from the 8-bit frame's; 12-bit (x16 + 8) %.2g px; "
      "bit_depth 0 against 16: %.2g px\n", worst, worst12, worst_auto);
  /* ×257: the same values exactly, equal to rounding (8.5e-14 px). ×16 + 8 on 12 bits is an
   * affine change of the levels that the quad search's 8-bit image rounds differently, so its
   * seeds differ and the fit stops elsewhere inside its 1e-4 px convergence: 6.7e-7 px
   * measured. A wrong bit depth or byte order would be off by pixels or find no tags. */
  CHECK (worst < 3e-13);
  CHECK (worst12 < 2e-6);
  CHECK (worst_auto == 0.0);

  /* A ROI of a bigger 16-bit Mat holding the frame: its rows keep the parent's step. */
  cv::Mat big (H + 50, W + 70, CV_16UC1, cv::Scalar (30000));
  cv::Rect r (41, 23, W, H);
  wide.copyTo (big (r));
  tagpose::Detector det_roi;
  std::vector<tagpose::Tag> e = det_roi.detect (big (r));
  double worst_roi = 0;
  CHECK (e.size () == b.size ());
  for (std::size_t i = 0; i < e.size () && i < b.size (); i++) {
    CHECK (e[i].id == b[i].id);
    for (int k = 0; k < 4; k++)
      worst_roi = std::max (worst_roi, cv::norm (e[i].corners[k] - b[i].corners[k]));
  }
  std::printf ("  16-bit ROI: %zu tags, corners %.2g px from the frame's own\n", e.size (),
      worst_roi);
  /* Only the ROI's pixels are read: bit-identical to the frame's own Mat. */
  CHECK (worst_roi == 0.0);
}

void
test_roi ()
{
  const int ox = 48, oy = 24;   // multiples of 8: the decimated quad search's tiles line up
  cv::Mat big (H + 2 * oy + 8, W + ox + 40, CV_8UC1, cv::Scalar (200));   // the render's background
  cv::Mat roi = big (cv::Rect (ox, oy, W, H));
  scene.frames[0].copyTo (roi);
  CHECK (!roi.isContinuous () && roi.step[0] == std::size_t (big.cols));

  tagpose::Detector::Params p;
  p.camera = tagpose::Camera::load (scene.camera_path);
  p.quad_decimate = 2;
  tagpose::Detector a (p), b (p);
  std::vector<tagpose::Tag> on_roi = a.detect (roi);
  std::vector<tagpose::Tag> on_copy = b.detect (roi.clone ());
  CHECK (on_roi.size () == 9);
  /* The ROI is read with its parent's step: the same pixels, the same corners, bit for bit. */
  std::vector<TagposeTag> as_meta;
  for (const tagpose::Tag &t : on_copy) {
    TagposeTag m = TagposeTag ();
    m.id = t.id;
    m.hamming = t.hamming;
    m.decision_margin = float (t.margin);
    m.center[0] = t.center.x;
    m.center[1] = t.center.y;
    for (int c = 0; c < 4; c++) {
      m.corners[c][0] = t.corners[c].x;
      m.corners[c][1] = t.corners[c].y;
    }
    m.refined = t.refined;
    m.tracked = t.tracked;
    m.bloom_px = t.bloom_px;
    m.saturated_fraction = float (t.saturated_fraction);
    as_meta.push_back (m);
  }
  check_tags_equal (as_meta, on_roi, "ROI against its copy");

  /* The whole Mat: the same tags, corners shifted by the offset (the lens model would be off
   * by the offset too: both without it). Not to the bit: libapriltag fits its quads in single
   * precision in the coordinates it is given, so its corners move by ~1e-5 px with the origin
   * (1.5e-5 px measured here without the edge fit), and the edge fit seeded there by less. */
  p.camera.reset ();
  tagpose::Detector c (p), d (p);
  std::vector<tagpose::Tag> in_roi = c.detect (roi), whole = d.detect (big);
  CHECK (in_roi.size () == 9 && whole.size () == 9);
  double worst = 0;
  for (std::size_t i = 0; i < 9; i++) {
    CHECK (in_roi[i].id == whole[i].id);
    for (int k = 0; k < 4; k++) {
      cv::Point2d diff = whole[i].corners[k] - in_roi[i].corners[k] - cv::Point2d (ox, oy);
      worst = std::max (worst, std::max (std::fabs (diff.x), std::fabs (diff.y)));
    }
  }
  std::printf ("  ROI: corners equal to its copy's; whole Mat's minus the offset within %.3g px\n",
      worst);
  /* Measured 7.3e-6 px. */
  CHECK_AT (worst <= 2e-5, std::to_string (worst) + " px");
}

/* ---- OpenCV's conventions ---- */

/* The joint pose's rvec/tvec through cv::projectPoints with cameraMatrix() and distCoeffs()
 * land on the corners with the pose's own RMS: the pose is OpenCV's solvePnP convention. */
void
test_opencv_conventions ()
{
  tagpose::Camera cam = tagpose::Camera::load (scene.camera_path);
  tagpose::Array array = tagpose::Array::load (scene.lut_path);
  tagpose::Detector::Params dp;
  dp.camera = cam;
  tagpose::Detector det (dp);
  tagpose::EstimateParams ep;
  ep.mode = tagpose::Mode::Joint;
  ep.solver = tagpose::Solver::SqPnP;
  std::vector<tagpose::Tag> tags = det.detect (scene.frames[1]);
  tagpose::Estimate est = tagpose::estimate (tags, array, cam, ep);
  CHECK (est.pose.valid () && est.rejected_ids.empty ());

  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> seen, projected;
  for (const tagpose::Tag &t : tags) {
    if (!array.contains (t.id))
      continue;
    std::array<cv::Point3d, 4> o = array.objectPoints (t.id);
    obj.insert (obj.end (), o.begin (), o.end ());
    seen.insert (seen.end (), t.corners.begin (), t.corners.end ());
  }
  cv::projectPoints (obj, est.pose.rvec (), est.pose.tvec (), cam.cameraMatrix (),
      cam.distCoeffs (), projected);
  double sum = 0;
  for (std::size_t i = 0; i < seen.size (); i++) {
    cv::Point2d d = projected[i] - seen[i];
    sum += d.dot (d);
  }
  double rms = std::sqrt (sum / seen.size ());
  std::printf ("  cv::projectPoints RMS %.9f px, the pose's %.9f px\n", rms, est.pose.rms_px);
  CHECK (std::fabs (rms - est.pose.rms_px) <= 1e-9 * est.pose.rms_px);
  /* rvec is R's: cv::Rodrigues gives R back. */
  cv::Matx33d R;
  cv::Rodrigues (est.pose.rvec (), R);
  CHECK (cv::norm (R - est.pose.R, cv::NORM_INF) <= 1e-12);
  CHECK (cam.size == cv::Size (W, H) && cam.dist.size () == 5 && cam.dist[0] == -0.08);
}

/* ---- Defaults ---- */

/* The default of property @name of element @factory. */
GValue
element_default (const char *factory, const char *name)
{
  GstElement *e = gst_element_factory_make (factory, NULL);
  CHECK_AT (e != NULL, factory);
  GParamSpec *spec = g_object_class_find_property (G_OBJECT_GET_CLASS (e), name);
  CHECK_AT (spec != NULL, std::string (factory) + " " + name);
  GValue v = G_VALUE_INIT;
  g_value_init (&v, G_PARAM_SPEC_VALUE_TYPE (spec));
  g_value_copy (g_param_spec_get_default_value (spec), &v);
  gst_object_unref (e);
  return v;
}

double
default_number (const char *factory, const char *name)
{
  GValue v = element_default (factory, name);
  if (G_VALUE_HOLDS_BOOLEAN (&v))
    return g_value_get_boolean (&v);
  GValue d = G_VALUE_INIT;
  g_value_init (&d, G_TYPE_DOUBLE);
  CHECK_AT (g_value_transform (&v, &d), name);
  double out = g_value_get_double (&d);
  g_value_unset (&v);
  return out;
}

std::string
default_nick (const char *factory, const char *name)
{
  GValue v = element_default (factory, name);
  GEnumClass *klass = G_ENUM_CLASS (g_type_class_ref (G_VALUE_TYPE (&v)));
  GEnumValue *ev = g_enum_get_value (klass, g_value_get_enum (&v));
  CHECK_AT (ev != NULL, name);
  std::string nick = ev->value_nick;
  g_type_class_unref (klass);
  g_value_unset (&v);
  return nick;
}

void
test_defaults ()
{
  tagpose::Detector::Params d;
  CHECK (d.family == default_nick ("apriltagdetect", "family"));
  CHECK (d.quad_decimate == default_number ("apriltagdetect", "quad-decimate"));
  CHECK (d.nthreads == default_number ("apriltagdetect", "nthreads"));
  CHECK (d.quad_sigma == default_number ("apriltagdetect", "quad-sigma"));
  CHECK (d.refine_edges == bool (default_number ("apriltagdetect", "refine-edges")));
  CHECK (d.decode_sharpening == default_number ("apriltagdetect", "decode-sharpening"));
  CHECK (d.max_hamming == default_number ("apriltagdetect", "max-hamming"));
  CHECK (d.min_margin == default_number ("apriltagdetect", "min-margin"));
  CHECK (d.border_px == default_number ("apriltagdetect", "border-px"));
  CHECK (d.refine_corners == bool (default_number ("apriltagdetect", "refine-corners")));
  CHECK (!d.camera);

  tagpose::EstimateParams e;
  CHECK (tagpose::solverName (e.solver) == default_nick ("pnp", "solver"));
  CHECK ((e.mode == tagpose::Mode::Joint ? "joint" : "per-tag") == default_nick ("pnp", "mode"));
  CHECK (e.reject_px == default_number ("pnp", "reject-px"));
  CHECK (e.max_rms_px == default_number ("pnp", "max-rms-px"));

  const tagpose::FusionParams &f = e.fusion;
  CHECK (f.mad_threshold == default_number ("madfuse", "mad-threshold"));
  const char *weights[] = { "none", "center", "lut" };
  CHECK (weights[int (f.weighting)] == default_nick ("madfuse", "weighting"));
  CHECK (f.center_m == default_number ("madfuse", "center-m"));
  CHECK (f.center_wmax == default_number ("madfuse", "center-wmax"));
  CHECK (f.center.x == default_number ("madfuse", "center-x"));
  CHECK (f.center.y == default_number ("madfuse", "center-y"));
  CHECK (f.min_tags == default_number ("madfuse", "min-tags"));
  CHECK (tagpose::MovingAverage (int (default_number ("madfuse", "window"))).window () == 1);

  /* max_hamming lowered for a family whose decode table would not fit, as the element does. */
  tagpose::Detector::Params big;
  big.family = "tagStandard52h13";
  tagpose::Detector det (big);
  CHECK (det.params ().max_hamming == tp_detector_max_hamming_for ("tagStandard52h13"));
  CHECK (det.params ().max_hamming < big.max_hamming);
}

/* ---- Errors ---- */

/* Runs @f, which must throw tagpose::Error with @code and exactly @message. */
void
expect_error (const std::function<void ()> &f, tagpose::ErrorCode code, const std::string &message,
    const std::string &what)
{
  try {
    f ();
  } catch (const tagpose::Error &e) {
    CHECK_AT (e.code () == code, what + ": code " + std::to_string (int (e.code ())) + ", "
        + e.what ());
    CHECK_AT (e.what () == message, what + ": \"" + e.what () + "\", not \"" + message + "\"");
    return;
  }
  fail (__FILE__, __LINE__, what + ": no tagpose::Error");
}

/* libtagpose's own message for a failed C call. */
std::string
c_message (GError **error)
{
  CHECK (*error != NULL);
  std::string m = (*error)->message;
  g_clear_error (error);
  return m;
}

void
test_errors ()
{
  GError *error = NULL;
  std::string missing = scene.dir + "/no-such.lut";
  CHECK (tp_lut_load (missing.c_str (), &error) == NULL);
  std::string message = c_message (&error);
  CHECK (message.find (missing) != std::string::npos);
  expect_error ([&] { tagpose::Array::load (missing); }, tagpose::ErrorCode::IO, message,
      "missing LUT");

  /* A camera file with a bad field: libtagpose names file, line and field. */
  std::string bad = scene.dir + "/bad-camera.yml";
  CHECK (g_file_set_contents (bad.c_str (), "%YAML:1.0\n---\nimage_width: 480\n"
      "image_height: 400\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
      "   data: [ 2500., 0., 242.5, 0., -2500., 197.5, 0., 0., 1. ]\n", -1, &error));
  TpCamera tp;
  CHECK (!tp_camera_load (bad.c_str (), &tp, &error));
  message = c_message (&error);
  CHECK (message.find (bad + ":") == 0);
  expect_error ([&] { tagpose::Camera::load (bad); }, tagpose::ErrorCode::Parse, message,
      "bad camera file");
  /* ... and a tagpose::Error is a std::runtime_error. */
  try {
    tagpose::Camera::load (bad);
    fail (__FILE__, __LINE__, "no exception");
  } catch (const std::runtime_error &e) {
    CHECK (e.what () == message);
  }

  /* Unknown family: tp_detector_new's message. */
  TpDetectorParams cp;
  tp_detector_params_init (&cp);
  cp.family = "tag99h99";
  CHECK (tp_detector_new (&cp, &error) == NULL);
  message = c_message (&error);
  tagpose::Detector::Params p;
  p.family = "tag99h99";
  expect_error ([&] { tagpose::Detector det (p); }, tagpose::ErrorCode::NotFound, message,
      "unknown family");

  /* setParams: a bad family is refused and the detector keeps its settings and its lens. */
  tagpose::Detector::Params good;
  good.camera = tagpose::Camera::load (scene.camera_path);
  tagpose::Detector keeps (good);
  std::vector<tagpose::Tag> before = keeps.detect (scene.frames[2]);
  expect_error ([&] { keeps.setParams (p); }, tagpose::ErrorCode::NotFound, message,
      "setParams with an unknown family");
  CHECK (keeps.params ().family == "tag36h11" && keeps.params ().camera);
  tagpose::Detector fresh (good);
  fresh.detect (scene.frames[2]);   // the same history: auto decimation follows the last frame
  fresh.detect (scene.frames[2]);
  keeps.detect (scene.frames[2]);
  std::vector<tagpose::Tag> after = keeps.detect (scene.frames[2]), want = fresh.detect (scene.frames[2]);
  CHECK (!before.empty () && after.size () == want.size ());
  for (std::size_t i = 0; i < after.size (); i++)
    for (int c = 0; c < 4; c++)
      CHECK (after[i].corners[c] == want[i].corners[c]);
  /* ... and a good change takes: without the corner fit, libapriltag's corners. */
  tagpose::Detector::Params raw = good;
  raw.refine_corners = false;
  keeps.setParams (raw);
  CHECK (!keeps.params ().refine_corners);
  for (const tagpose::Tag &t : keeps.detect (scene.frames[2]))
    CHECK (!t.refined);
  /* A moved-from detector says so rather than crash. */
  tagpose::Detector moved (std::move (keeps));
  CHECK (!moved.detect (scene.frames[2]).empty ());
  expect_error ([&] { keeps.detect (scene.frames[2]); }, tagpose::ErrorCode::InvalidArg,
      "tagpose::Detector: used after being moved from", "moved-from detector");

  /* Mats of other types are refused naming the type. */
  tagpose::Detector det;
  const std::string prefix = "tagpose::Detector::detect: ";
  auto refused = [&] (int type) {
    return prefix + "images of type " + cv::typeToString (type) + " are not supported: give a "
        "single-channel 8- or 16-bit image (CV_8UC1 or CV_16UC1, e.g. cv::cvtColor (bgr, gray, "
        "cv::COLOR_BGR2GRAY))";
  };
  for (int type : { CV_8UC3, CV_32FC1, CV_8UC4, CV_64FC1, CV_16SC1 }) {
    cv::Mat m (64, 64, type, cv::Scalar::all (0));
    expect_error ([&] { det.detect (m); }, tagpose::ErrorCode::InvalidArg, refused (type),
        cv::typeToString (type));
  }
  CHECK (refused (CV_8UC3).find ("CV_8UC3") != std::string::npos);
  {
    tagpose::Detector::Params bad;
    bad.bit_depth = 17;
    tagpose::Detector det17 (bad);
    cv::Mat m16 (64, 64, CV_16UC1, cv::Scalar (0));
    expect_error ([&] { det17.detect (m16); }, tagpose::ErrorCode::InvalidArg,
        prefix + "bit_depth 17 is not in 0..16", "bit_depth 17");
  }
  expect_error ([&] { det.detect (cv::Mat ()); }, tagpose::ErrorCode::InvalidArg,
      prefix + "the image is empty", "empty Mat");
  /* Too small an image: the core's own message. */
  std::vector<guint8> tiny (4 * 4);
  GArray *out = g_array_new (FALSE, FALSE, sizeof (TpDetection));
  tp_detector_params_init (&cp);
  TpDetector *cdet = tp_detector_new (&cp, &error);
  CHECK (cdet != NULL);
  CHECK (!tp_detector_detect (cdet, tiny.data (), 4, 4, 4, out, NULL, &error));
  message = c_message (&error);
  tp_detector_free (cdet);
  g_array_unref (out);
  expect_error ([&] { det.detect (cv::Mat (4, 4, CV_8UC1, cv::Scalar (0))); },
      tagpose::ErrorCode::InvalidArg, message, "4x4 image");

  /* Ids, cameras and settings. */
  tagpose::Array array = tagpose::Array::load (scene.lut_path);
  expect_error ([&] { array.objectPoints (MISSING_ID); }, tagpose::ErrorCode::NotFound,
      "tagpose::Array: no tag 4 in the array", "id not in the array");
  tagpose::Camera cam = tagpose::Camera::load (scene.camera_path);
  tagpose::Camera odd = cam;
  odd.dist.resize (3);
  expect_error ([&] { tagpose::estimate ({}, array, odd); }, tagpose::ErrorCode::InvalidArg,
      "tagpose::Camera: 3 distortion coefficients (OpenCV takes 0, 4, 5, 8, 12 or 14)",
      "3 coefficients");
  tagpose::EstimateParams ep;
  ep.fusion.min_tags = 0;
  expect_error ([&] { tagpose::estimate ({}, array, cam, ep); }, tagpose::ErrorCode::InvalidArg,
      "tagpose::estimate: fusion.min_tags 0 is not >= 1", "min_tags 0");
  std::vector<tagpose::TagPose> none;
  tagpose::FusionParams fp;
  fp.weighting = tagpose::Weighting::Center;
  expect_error ([&] { tagpose::fuse (none, array, fp); }, tagpose::ErrorCode::InvalidArg,
      "tagpose::fuse: weighting Center needs the image size or FusionParams::center > 0 "
      "(optical centre (-0.5, -0.5) px, image 0x0 px)", "center weighting without a size");
  expect_error ([&] { tagpose::solverFromName ("p3p"); }, tagpose::ErrorCode::InvalidArg,
      "tagpose::solverFromName: unknown solver \"p3p\" (known: apriltag, sqpnp, epnp, ippe, "
      "ippe-square, iterative)", "unknown solver");
  expect_error ([&] { tagpose::MovingAverage avg (0); }, tagpose::ErrorCode::InvalidArg,
      "tagpose::MovingAverage: window 0 is not >= 1", "window 0");

  /* No tags is no pose, not an error. */
  tagpose::Estimate est = tagpose::estimate ({}, array, cam);
  CHECK (!est.pose.valid () && est.pose.verdict == tagpose::Verdict::NoSolution);
  CHECK (std::string (tagpose::verdictName (est.pose.verdict)) == "no-solution");
}

/* Camera and Array round trips through their files. */
void
test_files ()
{
  tagpose::Camera cam = tagpose::Camera::load (scene.camera_path);
  std::string path = scene.dir + "/copy.json";
  cam.save (path);
  tagpose::Camera back = tagpose::Camera::load (path);
  CHECK (back.size == cam.size && back.K == cam.K && back.dist == cam.dist);
  CHECK (cv::norm (cam.cameraMatrix (), cv::Mat (cam.K), cv::NORM_INF) == 0);
  CHECK (cam.distCoeffs ().rows == 1 && cam.distCoeffs ().cols == 5);
  CHECK (tagpose::Camera::pinhole (cv::Size (W, H), 10, 10, 1, 2).distCoeffs ().empty ());

  tagpose::Array grid = tagpose::Array::grid ("tag36h11", 2, 3, 2.4, 1.3, 10, "um");
  CHECK (grid.size () == 6 && grid.unit () == "um" && grid.unitInMm () == 1e-3);
  CHECK (grid.ids () == (std::vector<int> { 10, 11, 12, 13, 14, 15 }));
  std::string lut = scene.dir + "/grid.lut";
  grid.save (lut);
  tagpose::Array again = tagpose::Array::load (lut);
  CHECK (again.family () == "tag36h11" && again.ids () == grid.ids ());
  for (int id : grid.ids ()) {
    CHECK (again.tagSize (id) == 2.4);
    std::array<cv::Point3d, 4> a = grid.objectPoints (id), b = again.objectPoints (id);
    for (int c = 0; c < 4; c++)
      CHECK (cv::norm (a[c] - b[c]) <= 1e-12);
    /* Corner 0 at (-s/2, +s/2) of the tag's centre, corner 2 at (+s/2, -s/2). */
    CHECK (std::fabs ((a[1].x - a[0].x) - 2.4) <= 1e-12 && std::fabs ((a[0].y - a[3].y) - 2.4)
        <= 1e-12);
  }
}

}  // namespace

int
main (int argc, char **argv)
{
  gst_init (&argc, &argv);
  const std::pair<const char *, void (*) ()> cases[] = {
    { "scene", make_scene },
    { "defaults are the elements'", test_defaults },
    { "same corners and poses as the elements", test_equal_to_elements },
    { "Mat ROI", test_roi },
    { "16-bit Mats", test_16bit },
    { "OpenCV conventions", test_opencv_conventions },
    { "errors", test_errors },
    { "files", test_files },
  };
  int failed = 0;

  for (const auto &c : cases) {
    std::printf ("[ RUN  ] %s\n", c.first);
    std::fflush (stdout);
    try {
      c.second ();
      std::printf ("[  OK  ] %s\n", c.first);
    } catch (const std::exception &e) {
      std::printf ("[ FAIL ] %s: %s\n", c.first, e.what ());
      failed++;
      if (c.second == make_scene)
        break;
    }
    std::fflush (stdout);
  }
  if (!scene.dir.empty ())
    std::filesystem::remove_all (scene.dir);
  std::printf ("%d cases failed\n", failed);
  return failed ? 1 : 0;
}
