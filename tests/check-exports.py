#!/usr/bin/env python3
# SPDX-License-Identifier: LGPL-2.1-or-later
"""Every symbol a tagpose shared library exports is a function its public headers declare
with TP_API, the plugin exports only GStreamer's two plugin entry points, and the core and the
plugin load none of the optional libraries (cairo, libpng, Ceres and its solvers, Aravis).
Usage:
check-exports.py SOURCE_ROOT LIBRARY.so [LIBRARY.so ...]"""
import glob
import re
import subprocess
import sys

root, libs = sys.argv[1], sys.argv[2:]
declared = set()
for header in glob.glob(root + '/lib/*/tagpose/*.h') + [root + '/lib/gst/tagpose-meta.h']:
    with open(header, encoding='utf-8') as f:
        declared |= {m.group(1) for m in re.finditer(r'TP_API[^;(]*?\b(\w+)\s*\(', f.read())}
failed = 0
for lib in libs:
    out = subprocess.run(['nm', '-D', '--defined-only', lib], check=True, capture_output=True,
                         text=True).stdout
    symbols = {line.split()[-1] for line in out.splitlines() if line.strip()}
    plugin = 'gsttagpose' in lib
    allowed = {'gst_plugin_tagpose_get_desc', 'gst_plugin_tagpose_register'} if plugin else declared
    extra = sorted(symbols - allowed)
    print('%s: %d exported, %d not declared TP_API%s' % (lib, len(symbols), len(extra),
          (': ' + ' '.join(extra[:20])) if extra else ''))
    optional = []
    if plugin or lib.endswith('/libtagpose.so'):
        loaded = subprocess.run(['ldd', lib], check=True, capture_output=True, text=True).stdout
        optional = sorted(set(re.findall(r'lib(cairo|png16|ceres|cholmod|glog|aravis)\b', loaded)))
        print('%s: loads %s' % (lib, ', '.join(optional) if optional else 'no optional library'))
    if not symbols or extra or optional:
        failed += 1
print('%d passed, %d failed' % (len(libs) - failed, failed))
sys.exit(1 if failed else 0)
