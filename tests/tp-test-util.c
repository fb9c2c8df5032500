/* tp-test-util.c — small helpers shared by the cmocka tests. */
#include "tp-test-util.h"

#include <glib/gstdio.h>

char *
tp_test_data_path (const char *name)
{
  const char *dir = g_getenv ("TAGPOSE_DATA_DIR");
  return g_build_filename (dir ? dir : "data", name, NULL);
}

char *
tp_test_tmpdir (void)
{
  GError *error = NULL;
  char *dir = g_dir_make_tmp ("tagpose-test-XXXXXX", &error);
  g_assert_no_error (error);
  return dir;
}

void
tp_test_rmtree (const char *dir)
{
  GDir *d = g_dir_open (dir, 0, NULL);
  const char *name;
  if (d == NULL)
    return;
  while ((name = g_dir_read_name (d)) != NULL) {
    char *path = g_build_filename (dir, name, NULL);
    if (g_file_test (path, G_FILE_TEST_IS_DIR))
      tp_test_rmtree (path);
    else
      g_unlink (path);
    g_free (path);
  }
  g_dir_close (d);
  g_rmdir (dir);
}
