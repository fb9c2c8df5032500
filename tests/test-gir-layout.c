/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-gir-layout.c — the TagposeMeta typelib of the build (GI_TYPELIB_PATH) against the C
 * structs and functions it describes: every record's size and every field's offset as the
 * compiler lays them out (a field of a type the scanner does not know is taken as a pointer
 * and shifts all after it, so a binding reads the wrong bytes), the boxed GTypes, and the
 * symbol of every accessor resolving to this process's function.
 */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <string.h>
#include <girepository.h>

#include "tagpose-meta.h"

typedef struct {
  const char *name;
  gsize offset;
} Field;

#define F(type, field) { #field, offsetof (type, field) }

/* The C layout of each record, in declaration order: every field the typelib shows. */
static const Field tag_fields[] = {
  F (TagposeTag, id), F (TagposeTag, hamming), F (TagposeTag, decision_margin),
  F (TagposeTag, center), F (TagposeTag, corners), F (TagposeTag, refined),
  F (TagposeTag, bloom_px), F (TagposeTag, saturated_fraction), F (TagposeTag, edge_cov),
  F (TagposeTag, bloom_shared_sd_px), F (TagposeTag, bloom_own_sd_px), F (TagposeTag, tracked),
  F (TagposeTag, profile_fitted),
};
static const Field tag_pose_fields[] = {
  F (TagposeTagPose, tag_id), F (TagposeTagPose, array_in_camera), F (TagposeTagPose, rms_px),
  F (TagposeTagPose, ambiguity), F (TagposeTagPose, center), F (TagposeTagPose, weight),
  F (TagposeTagPose, inlier), F (TagposeTagPose, tag_in_camera), F (TagposeTagPose, has_cov),
  F (TagposeTagPose, cov), F (TagposeTagPose, cov_shared),
};
static const Field pose_fields[] = { F (TpPose, R), F (TpPose, t) };
static const Field camera_fields[] = {
  F (TpCamera, width), F (TpCamera, height), F (TpCamera, K), F (TpCamera, dist),
  F (TpCamera, n_dist),
};
static const Field detection_meta_fields[] = {
  F (TagposeDetectionMeta, meta), F (TagposeDetectionMeta, family),
  F (TagposeDetectionMeta, width), F (TagposeDetectionMeta, height),
  F (TagposeDetectionMeta, n_tags), F (TagposeDetectionMeta, tags),
  F (TagposeDetectionMeta, n_border_dropped), F (TagposeDetectionMeta, has_camera),
  F (TagposeDetectionMeta, camera), F (TagposeDetectionMeta, camera_file),
};
static const Field pose_meta_fields[] = {
  F (TagposePoseMeta, meta), F (TagposePoseMeta, solver), F (TagposePoseMeta, mode),
  F (TagposePoseMeta, unit_in_mm), F (TagposePoseMeta, n_unknown),
  F (TagposePoseMeta, n_failed), F (TagposePoseMeta, n_tag_poses),
  F (TagposePoseMeta, tag_poses), F (TagposePoseMeta, joint_valid), F (TagposePoseMeta, joint),
  F (TagposePoseMeta, joint_rms_px), F (TagposePoseMeta, joint_n_used),
  F (TagposePoseMeta, joint_n_rejected), F (TagposePoseMeta, fused_done),
  F (TagposePoseMeta, fused_valid), F (TagposePoseMeta, fused),
  F (TagposePoseMeta, fused_rms_px), F (TagposePoseMeta, fused_n_used),
  F (TagposePoseMeta, fused_n_rejected), F (TagposePoseMeta, joint_has_cov),
  F (TagposePoseMeta, joint_cov), F (TagposePoseMeta, fused_has_cov),
  F (TagposePoseMeta, fused_cov),
};

typedef struct {
  const char *gi_name;      /* name in the namespace */
  const char *c_name;
  gsize size;
  const Field *fields;
  guint n_fields;
  GType gtype;              /* G_TYPE_NONE for the metas (plain records) */
} Record;

static GIRepository *repo;
static GITypelib *typelib;

static int
setup (void **state)
{
  GError *error = NULL;

  repo = g_irepository_get_default ();
  typelib = g_irepository_require (repo, "TagposeMeta", "1.0", 0, &error);
  if (typelib == NULL)
    fail_msg ("TagposeMeta-1.0 (GI_TYPELIB_PATH=%s): %s", g_getenv ("GI_TYPELIB_PATH"),
        error->message);
  print_message ("typelib %s\n", g_irepository_get_typelib_path (repo, "TagposeMeta"));
  return 0;
}

/* The typelib's record @r against its C layout. */
static void
check_record (const Record *r)
{
  GIBaseInfo *info = g_irepository_find_by_name (repo, "TagposeMeta", r->gi_name);

  if (info == NULL || g_base_info_get_type (info) != GI_INFO_TYPE_STRUCT)
    fail_msg ("TagposeMeta.%s (%s): not a record of the typelib", r->gi_name, r->c_name);
  GIStructInfo *st = (GIStructInfo *) info;
  if (g_struct_info_get_size (st) != r->size)
    fail_msg ("TagposeMeta.%s: %zu bytes in the typelib, sizeof (%s) = %zu", r->gi_name,
        g_struct_info_get_size (st), r->c_name, r->size);
  if ((guint) g_struct_info_get_n_fields (st) != r->n_fields)
    fail_msg ("TagposeMeta.%s: %d fields in the typelib, %u in %s's table here (a field "
        "added to the struct goes into tests/test-gir-layout.c too)", r->gi_name,
        g_struct_info_get_n_fields (st), r->n_fields, r->c_name);
  for (guint i = 0; i < r->n_fields; i++) {
    GIFieldInfo *field = g_struct_info_get_field (st, (gint) i);
    const char *name = g_base_info_get_name ((GIBaseInfo *) field);
    if (strcmp (name, r->fields[i].name) != 0)
      fail_msg ("TagposeMeta.%s field %u: \"%s\" in the typelib, \"%s\" in C", r->gi_name, i,
          name, r->fields[i].name);
    if ((gsize) g_field_info_get_offset (field) != r->fields[i].offset)
      fail_msg ("%s.%s: offset %d in the typelib, %zu in C", r->c_name, name,
          g_field_info_get_offset (field), r->fields[i].offset);
    g_base_info_unref ((GIBaseInfo *) field);
  }
  GType gtype = g_registered_type_info_get_g_type ((GIRegisteredTypeInfo *) info);
  if (gtype != r->gtype)
    fail_msg ("TagposeMeta.%s: GType %s in the typelib, %s expected", r->gi_name,
        g_type_name (gtype), g_type_name (r->gtype));
  g_base_info_unref (info);
}

static void
test_records (void **state)
{
#define RECORD(gi, c, fields, gtype) { gi, #c, sizeof (c), fields, G_N_ELEMENTS (fields), gtype }
  const Record records[] = {
    RECORD ("Tag", TagposeTag, tag_fields, TAGPOSE_TYPE_TAG),
    RECORD ("TagPose", TagposeTagPose, tag_pose_fields, TAGPOSE_TYPE_TAG_POSE),
    RECORD ("Pose", TpPose, pose_fields, TAGPOSE_TYPE_POSE),
    RECORD ("Camera", TpCamera, camera_fields, TAGPOSE_TYPE_CAMERA),
    RECORD ("DetectionMeta", TagposeDetectionMeta, detection_meta_fields, G_TYPE_NONE),
    RECORD ("PoseMeta", TagposePoseMeta, pose_meta_fields, G_TYPE_NONE),
  };
#undef RECORD
  for (guint i = 0; i < G_N_ELEMENTS (records); i++)
    check_record (&records[i]);
}

typedef struct {
  const char *record;       /* NULL: a function of the namespace */
  const char *name;         /* as a binding calls it */
  gpointer function;        /* the C function it must resolve to */
} Callable;

/* The function @c->name of the typelib (a method of @c->record, or of the namespace). */
static GIFunctionInfo *
find_callable (const Callable *c)
{
  if (c->record == NULL) {
    GIBaseInfo *info = g_irepository_find_by_name (repo, "TagposeMeta", c->name);
    if (info != NULL && g_base_info_get_type (info) != GI_INFO_TYPE_FUNCTION) {
      g_base_info_unref (info);
      return NULL;
    }
    return (GIFunctionInfo *) info;
  }
  GIBaseInfo *record = g_irepository_find_by_name (repo, "TagposeMeta", c->record);
  if (record == NULL)
    return NULL;
  GIFunctionInfo *method = g_struct_info_find_method ((GIStructInfo *) record, c->name);
  g_base_info_unref (record);
  return method;
}

/* Every accessor is in the typelib (none dropped as not introspectable) and its symbol, looked
 * up in the library the typelib names, is this process's function. */
static void
test_callables (void **state)
{
#define C(record, name, fn) { record, name, (gpointer) fn }
  const Callable callables[] = {
    C (NULL, "buffer_get_detection_meta", tagpose_buffer_get_detection_meta),
    C (NULL, "buffer_get_pose_meta", tagpose_buffer_get_pose_meta),
    C ("DetectionMeta", "get_family", tagpose_detection_meta_get_family),
    C ("DetectionMeta", "get_failed", tagpose_detection_meta_get_failed),
    C ("DetectionMeta", "get_n_tags", tagpose_detection_meta_get_n_tags),
    C ("DetectionMeta", "get_tag", tagpose_detection_meta_get_tag),
    C ("DetectionMeta", "get_tags", tagpose_detection_meta_get_tags),
    C ("DetectionMeta", "get_camera", tagpose_detection_meta_get_camera),
    C ("DetectionMeta", "get_camera_file", tagpose_detection_meta_get_camera_file),
    C ("Tag", "get_corners", tagpose_tag_get_corners),
    C ("Tag", "get_center", tagpose_tag_get_center),
    C ("PoseMeta", "get_solver", tagpose_pose_meta_get_solver),
    C ("PoseMeta", "get_joint", tagpose_pose_meta_get_joint),
    C ("PoseMeta", "get_fused", tagpose_pose_meta_get_fused),
    C ("PoseMeta", "get_joint_covariance", tagpose_pose_meta_get_joint_covariance),
    C ("PoseMeta", "get_fused_covariance", tagpose_pose_meta_get_fused_covariance),
    C ("PoseMeta", "get_n_tag_poses", tagpose_pose_meta_get_n_tag_poses),
    C ("PoseMeta", "get_tag_pose", tagpose_pose_meta_get_tag_pose),
    C ("PoseMeta", "get_tag_poses", tagpose_pose_meta_get_tag_poses),
    C ("PoseMeta", "set_tag_poses", tagpose_pose_meta_set_tag_poses),
    C ("TagPose", "get_pose", tagpose_tag_pose_get_pose),
    C ("TagPose", "get_covariance", tagpose_tag_pose_get_covariance),
    C ("Pose", "get_xyz_euler", tagpose_pose_get_xyz_euler),
    C ("Pose", "get_quaternion", tagpose_pose_get_quaternion),
  };
#undef C
  for (guint i = 0; i < G_N_ELEMENTS (callables); i++) {
    const Callable *c = &callables[i];
    GIFunctionInfo *fn = find_callable (c);
    gpointer address = NULL;

    if (fn == NULL)
      fail_msg ("TagposeMeta.%s%s%s: not in the typelib", c->record ? c->record : "",
          c->record ? "." : "", c->name);
    const char *symbol = g_function_info_get_symbol (fn);
    if (!g_typelib_symbol (typelib, symbol, &address) || address != c->function)
      fail_msg ("%s: the typelib's library gives %p, this process has it at %p", symbol,
          address, c->function);
    g_base_info_unref ((GIBaseInfo *) fn);
  }
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_records),
    cmocka_unit_test (test_callables),
  };

  /* The typelib's meta API types register GStreamer meta tags, as the scanner's dumper did. */
  gst_init (NULL, NULL);
  return cmocka_run_group_tests (tests, setup, NULL);
}
