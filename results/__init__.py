"""Reading what a run left: the one run-folder reader, the report, the seeds table
(results/README.md).
"""
