"""Where the repository is: experiments.yaml, results/ and benchmarks/ sit at its root."""
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
