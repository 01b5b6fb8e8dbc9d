format: jb-book
root: intro
parts:
  - caption: What the reproduction found
    chapters:
      - file: evaluation
      - file: fidelity
      - file: summary
      - file: future_work
      - file: conclusion
  - caption: The thesis's background, and the code
    chapters:
      - file: foundations
      - file: deep_rl
      - file: implementation
  - caption: Try it
    chapters:
      - file: playground
  - caption: Appendix
    chapters:
      - file: appendix_saturation
      - file: appendix_critics
      - file: appendix_exploration
      - file: appendix_literal
      - file: status
