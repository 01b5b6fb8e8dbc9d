format: jb-book
root: intro
chapters:
  - file: implementation
  - file: status
