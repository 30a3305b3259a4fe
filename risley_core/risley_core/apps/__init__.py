"""
The applications on top of the library: the `risley` command (`cli`), the paper's
analyses and their report (`analysis`), the Fig. 9 demo (`demo`), the solver benchmark
(`bench`), the ranging study (`ranging_study`) and the scoring and figures of the
experiments (`evaluation`).

May import every part of risley_core; nothing in the library imports it.
"""
