#!/usr/bin/env python3
"""Prints one line per test case from the JUnit XML files of a catkin test run, then "N passed, N failed"."""
import glob
import os
import sys
import xml.etree.ElementTree as ET

results_dir = sys.argv[1]
passed = failed = 0
files = sorted(glob.glob(os.path.join(results_dir, "*.xml")))
if not files:
    print("no test results in %s" % results_dir)
    print("0 passed, 1 failed")
    sys.exit(1)
for path in files:
    suite_file = os.path.basename(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        print("FAIL  %s (unreadable result: %s)" % (suite_file, e))
        failed += 1
        continue
    cases = list(root.iter("testcase"))
    if not cases:
        # rostest writes a result without cases when the test node never reported.
        print("FAIL  %s (no test cases ran)" % suite_file)
        failed += 1
        continue
    for case in cases:
        name = "%s.%s" % (case.get("classname", ""), case.get("name", ""))
        bad = case.find("failure") is not None or case.find("error") is not None
        skipped = case.find("skipped") is not None or case.get("status") == "notrun"
        if skipped:
            print("SKIP  %s" % name)
            continue
        if bad:
            failed += 1
            node = case.find("failure") if case.find("failure") is not None else case.find("error")
            msg = (node.get("message") or node.text or "").strip().splitlines()
            print("FAIL  %s  %s" % (name, msg[0][:200] if msg else ""))
        else:
            passed += 1
            print("ok    %s (%ss)" % (name, case.get("time", "?")))
print("%d passed, %d failed" % (passed, failed))
sys.exit(1 if failed else 0)
