"""Analysis of plans and episodes: the full-preview viability oracle (``viability``) and
the figures (``figures``)."""
