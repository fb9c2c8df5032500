/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-pose.h — rigid transforms and rotation conversions.
 *
 * Conventions (see docs/CONVENTIONS.md):
 *  - A TpPose maps source coordinates to destination coordinates: X_dst = R·X_src + t.
 *    "The pose of the array in the camera" maps array coordinates to camera coordinates.
 *  - R is row-major 3×3; t is in the caller's length unit (LUT units, millimetres by default).
 *  - Angles are radians in this header; Euler angles are R = Rz(rz)·Ry(ry)·Rx(rx).
 *  - Quaternions are (w, x, y, z), unit norm, w >= 0 on output.
 */
#pragma once

#include <tagpose/tp-export.h>
#include <glib.h>

G_BEGIN_DECLS

/* A rigid transform X_dst = R·X_src + t. Plain value type, no ownership. */
typedef struct {
  double R[9]; /* rotation, row-major: R[3*row + col] */
  double t[3]; /* translation, caller's length unit */
} TpPose;

/* Sets @p to the identity transform. */
TP_API void tp_pose_identity (TpPose *p);

/* @out = @a ∘ @b, i.e. X -> a(b(X)). @out may alias @a or @b. */
TP_API void tp_pose_compose (const TpPose *a, const TpPose *b, TpPose *out);

/* @out = inverse of @p. @out may alias @p. */
TP_API void tp_pose_invert (const TpPose *p, TpPose *out);

/* @out = R·@x + t. @out may alias @x. */
TP_API void tp_pose_apply (const TpPose *p, const double x[3], double out[3]);

/* @out = R·@x (rotation only). @out may alias @x. */
TP_API void tp_rot_apply (const double R[9], const double x[3], double out[3]);

/* R = Rz(rz)·Ry(ry)·Rx(rx); angles in radians. */
TP_API void tp_rot_from_euler (double rx, double ry, double rz, double R[9]);

/* Inverse of tp_rot_from_euler; ry in [-pi/2, pi/2], rx and rz in (-pi, pi]. At gimbal
 * lock (|ry| = pi/2) rx is set to 0. */
TP_API void tp_rot_to_euler (const double R[9], double *rx, double *ry, double *rz);

/* Unit quaternion (w, x, y, z) to rotation matrix; @q need not be normalised. */
TP_API void tp_rot_from_quat (const double q[4], double R[9]);

/* Rotation matrix to unit quaternion (w, x, y, z) with w >= 0. */
TP_API void tp_rot_to_quat (const double R[9], double q[4]);

/* Rotation vector (axis · angle, radians) to matrix (Rodrigues). */
TP_API void tp_rot_from_rvec (const double r[3], double R[9]);

/* Rotation matrix to rotation vector (axis · angle, radians, angle in [0, pi]). */
TP_API void tp_rot_to_rvec (const double R[9], double r[3]);

/* Angle in radians of the rotation Ra^T·Rb, in [0, pi]. */
TP_API double tp_rot_angle_between (const double Ra[9], const double Rb[9]);

/* Replaces @R by the nearest rotation matrix in the Frobenius norm (SVD-free, via the top
 * eigenvector of Horn's 4×4 quaternion matrix); always proper (det +1), even for det(@R) <= 0. */
TP_API void tp_rot_orthonormalize (double R[9]);

/* Builds a pose from x, y, z (length unit) and rx, ry, rz in degrees (R = Rz·Ry·Rx). */
TP_API void tp_pose_from_xyz_euler_deg (double x, double y, double z,
    double rx_deg, double ry_deg, double rz_deg, TpPose *out);

/* Splits a pose into x, y, z and rx, ry, rz in degrees (R = Rz·Ry·Rx). Any output may be NULL. */
TP_API void tp_pose_to_xyz_euler_deg (const TpPose *p, double xyz[3], double euler_deg[3]);

/* An angle (or a difference of two) in degrees wrapped into (−180, 180]. */
TP_API double tp_angle_wrap_deg (double deg);

/* The six pose parameters, in the order of a pose option "X,Y,Z,RX,RY,RZ" and of the posesink
 * CSV: x, y, z (length unit) and the Euler angles rx, ry, rz (degrees at the interfaces,
 * R = Rz·Ry·Rx). The one axis enum of all tagpose libraries (trajectories, staircases;
 * TpStepsAxis in tp-steps.h is an alias of it). */
typedef enum {
  TP_AXIS_X,
  TP_AXIS_Y,
  TP_AXIS_Z,
  TP_AXIS_RX,
  TP_AXIS_RY,
  TP_AXIS_RZ,
  TP_N_AXES
} TpAxis;

/* The axis called @name ("x", "y", "z", "rx", "ry", "rz", any case). FALSE if unknown
 * (@axis untouched). */
TP_API gboolean tp_axis_from_name (const char *name, TpAxis *axis);

/* The name of @axis ("x" ... "rz"). Static string; NULL (with a critical) if invalid. */
TP_API const char *tp_axis_name (TpAxis axis);

G_END_DECLS
