# Jupyter Book 1.x configuration. It sits at the repository root: `jupyter-book build book/`
# finds it from there and writes the HTML to _build/html.
title: "Deep RL for Continuous Control: an executable reproduction"
author: The ddpg-thesis authors
copyright: "2026"
only_build_toc_files: true

execute:
  # Chapters run when their source changed; results are cached in _build/.jupyter_cache.
  execute_notebooks: cache
  timeout: 1800
  allow_errors: false

parse:
  myst_enable_extensions:
    - amsmath
    - dollarmath
    - colon_fence

sphinx:
  # MathJax served with the book (a copy from the package, not a CDN): formulas render
  # offline.
  extra_extensions:
    - sphinx-mathjax-offline
    # The notebook client waits for every output of a cell, or fails (ddpg/book/build.py).
    - ddpg.book.build
  config:
    nb_execution_raise_on_error: true
    # Import-time chatter (GLFW without a display, MJX's optional warp) is not content.
    nb_output_stderr: remove
    # Keep "--profile" as typed in glued commands (no en dashes).
    smartquotes: false
    nb_execution_show_tb: true
