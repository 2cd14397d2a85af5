"""GUI panels, one module each. This browser's view controls come first, then its own panels in tabs (Review
first), then the panels every browser shares (the project, the pipeline, the results) in tabs of their own:
viser's shared GUI and a browser's GUI are separate trees, so one tab group cannot hold both."""

BROWSER_TABS = ("Review", "Walls", "Evidence", "Ground truth")
SHARED_TABS = ("Project", "Pipeline", "Metrics", "Export")
ORDER = {"view": 0.0, "browser": 1.0, "shared": 2.0}
