"""Reports: paper-style PDF figures (``plots``) and the self-contained report.html (``html``)."""
