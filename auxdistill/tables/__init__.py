"""auxdistill-tables: the paper's four result tables and the learning-curve figures, regenerated
from run directories under results/ (format: docs/run_directory.md).

collect.py reads run directories, layouts.py describes each table's layout, paper.py holds the
paper's reported numbers (shown only with with_paper=true, labelled as the paper's), render.py
writes Markdown and LaTeX, figures.py draws PNGs, cli.py is the entry point."""
