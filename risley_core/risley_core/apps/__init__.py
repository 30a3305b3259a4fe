"""
The applications on top of the library: the `risley` command and one module per subcommand.

The `risley` command (`cli`) and its subcommands, each a module (`cli` says what one
provides): `trace`, `locate`, `solve` (their requests and batches in `pointing`), the
report of the paper's analyses (`analysis`, computed by `risley_core.studies`), the Fig. 9
demo (`demo`), the solver benchmark (`bench`), the error budget (`budget`), the ranging
study (`ranging_study`) and the in-process loop (`loop_study`).

May import every part of risley_core; nothing in the library imports it.
"""
