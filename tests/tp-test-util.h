/* tp-test-util.h — small helpers shared by the cmocka tests. */
#pragma once

#include <glib.h>

/* Absolute path of a file in data/ (TAGPOSE_DATA_DIR). g_free() the result. */
char *tp_test_data_path (const char *name);

/* A fresh temporary directory for this test binary; removed by tp_test_rmtree(). */
char *tp_test_tmpdir (void);

/* Recursively removes @dir (a directory made by tp_test_tmpdir). */
void tp_test_rmtree (const char *dir);
