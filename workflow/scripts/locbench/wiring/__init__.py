"""The wiring between the config, the file layout and the stages: where every file of the
workflow lives (layout) and which jobs are heavy enough to be measured (jobs). Plain Python,
read by the rules, the acceptance tests and the performance harness alike, so that a change of
layout is made once."""
