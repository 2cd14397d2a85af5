"""GUI panels, one module each. Shared panels (server GUI) and per-browser ones (client GUI) interleave in
one column, placed by ORDER: the project and pipeline, then this browser's work, then results."""

ORDER = {"Project": 0.0, "Pipeline": 1.0, "Workspace": 2.0, "Review": 3.0, "Ground truth": 4.0,
         "Ground truth files": 5.0, "Metrics": 6.0, "Export": 7.0}
