"""How the configuration, the file layout and the stages are wired together: where every
file of the workflow lives (layout), which jobs are heavy enough to be measured (jobs), and
what each rule's stage takes from the configuration (options). Plain Python, read by the
rules, the acceptance tests and the performance harness alike, so that each is written once."""
