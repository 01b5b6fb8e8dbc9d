format: jb-book
root: intro
chapters:
  - file: foundations
  - file: deep_rl
  - file: implementation
  - file: fidelity
  - file: evaluation
  - file: conclusion
  - file: summary
  - file: status
