/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-trajectory.h — poses of the array in the camera, frame by frame.
 *
 * A trajectory is a list of distinct poses ("positions"), each shown for the same number of
 * consecutive frames; frame numbers past its length wrap around, so a camera can loop it.
 * Motions are given as six parameters x, y, z (LUT unit) and rx, ry, rz (degrees,
 * R = Rz·Ry·Rx) that are added, not composed: rotations stay about the array's origin, as the
 * posesink CSV describes a pose. Used by tagpose-render and tagpose-fakecam.
 */
#pragma once

#include <tagpose/tp-export.h>
#include <glib.h>
#include <tagpose/tp-camera.h>
#include <tagpose/tp-lut.h>
#include <tagpose/tp-pose.h>
#include <tagpose/tp-posecsv.h>

G_BEGIN_DECLS

/* TpAxis, tp_axis_from_name() and tp_axis_name(): tp-pose.h (libtagpose). */

/* Opaque; free with tp_trajectory_free(). */
typedef struct _TpTrajectory TpTrajectory;

/* Parses "X,Y,Z,RX,RY,RZ" (millimetres and degrees) into @params: lengths divided by
 * @unit_in_mm (millimetres per LUT unit), so in the LUT unit; angles in degrees. */
TP_API gboolean tp_pose_params_parse (const char *text, double unit_in_mm, double params[TP_N_AXES],
    GError **error);

/* The poses @poses[0 .. @n_poses - 1] (copied), each for @frames_per_pose frames. Fails
 * (TAGPOSE_ERROR_INVALID_ARG) for no poses, @frames_per_pose 0 or a non-finite pose. */
TP_API TpTrajectory *tp_trajectory_new (const TpPose *poses, guint n_poses, guint frames_per_pose,
    GError **error);

/* One pose, @params (LUT unit, degrees), for one frame. */
TP_API TpTrajectory *tp_trajectory_new_static (const double params[TP_N_AXES], GError **error);

/* The staircase of the paper's §5.3: parameter @axis of @base goes 0, 1, ..., @steps steps of
 * @step (LUT unit, or degrees for rx, ry, rz) forward and back to 0, 2·@steps + 1 positions of
 * @frames_per_position frames each; the other parameters stay at @base. */
TP_API TpTrajectory *tp_trajectory_new_staircase (const double base[TP_N_AXES], TpAxis axis,
    double step, guint steps, guint frames_per_position, GError **error);

/* A sine along @axis: frame i shows @base with @axis moved by
 * @amplitude · sin(2π · i / @period_frames) (LUT unit, or degrees); one period of
 * @period_frames >= 2 frames, each its own position. */
TP_API TpTrajectory *tp_trajectory_new_sine (const double base[TP_N_AXES], TpAxis axis,
    double amplitude, guint period_frames, GError **error);

/* @n poses drawn uniformly in @base ± @half_range (per parameter, >= 0) with GLib's GRand
 * seeded by the two 32-bit halves of @seed; one frame each. */
TP_API TpTrajectory *tp_trajectory_new_random (const double base[TP_N_AXES],
    const double half_range[TP_N_AXES], guint n, gint64 seed, GError **error);

/* The poses of a posesink CSV file (tp_pose_csv_load; LUT units), one frame each. Rows
 * without a pose are skipped and counted in *@n_skipped (may be NULL). Fails when the file
 * cannot be read or has no pose (TAGPOSE_ERROR_NOT_FOUND). */
TP_API TpTrajectory *tp_trajectory_load (const char *path, guint *n_skipped, GError **error);

/* Parses "AXIS,STEP,STEPS,FRAMES" (STEP in mm or degrees) into a staircase about @base (LUT
 * unit, degrees). Errors quote @spec. */
TP_API TpTrajectory *tp_trajectory_parse_staircase (const char *spec, const double base[TP_N_AXES],
    double unit_in_mm, GError **error);

/* Parses "AXIS,AMPLITUDE,PERIOD" (AMPLITUDE in mm or degrees, PERIOD in frames) into a sine
 * about @base (LUT unit, degrees). Errors quote @spec. */
TP_API TpTrajectory *tp_trajectory_parse_sine (const char *spec, const double base[TP_N_AXES],
    double unit_in_mm, GError **error);

TP_API void tp_trajectory_free (TpTrajectory *trajectory);

/* Frames in one pass: positions × frames per position. */
TP_API guint64 tp_trajectory_get_length (const TpTrajectory *trajectory);

/* Number of distinct positions. */
TP_API guint tp_trajectory_get_n_positions (const TpTrajectory *trajectory);

/* Frames each position is shown for. */
TP_API guint tp_trajectory_get_frames_per_position (const TpTrajectory *trajectory);

/* The position shown at @frame (any frame number: the trajectory repeats). */
TP_API guint tp_trajectory_position_of_frame (const TpTrajectory *trajectory, guint64 frame);

/* The pose of @position (< n_positions). Borrowed, valid while @trajectory lives. */
TP_API const TpPose *tp_trajectory_get_position (const TpTrajectory *trajectory, guint position);

/* The pose at @frame. Borrowed, valid while @trajectory lives. */
TP_API const TpPose *tp_trajectory_pose_at (const TpTrajectory *trajectory, guint64 frame);

/* The ground truth of @frame in posesink's format: the pose at @frame, @pts_ns, tags_used =
 * the tags of @lut whose four corners project into @cam's image area
 * [-0.5, w - 0.5] × [-0.5, h - 0.5], no tag rejected, rms_px 0. */
TP_API void tp_trajectory_truth_row (const TpTrajectory *trajectory, guint64 frame, gint64 pts_ns,
    const TpLut *lut, const TpCamera *cam, TpPoseRow *row);

G_END_DECLS
