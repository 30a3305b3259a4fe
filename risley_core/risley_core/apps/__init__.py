"""
The applications on top of the library: the command, the analysis report, demo, benchmark.

The `risley` command (`cli`), the report of the paper's analyses (`analysis`, computed by
`risley_core.studies`), the Fig. 9 demo (`demo`), the solver benchmark (`bench`) and the
ranging study (`ranging_study`).

May import every part of risley_core; nothing in the library imports it.
"""
