"""The paper's Section 4 reproduced: cases, figures, Markdown and HTML."""
