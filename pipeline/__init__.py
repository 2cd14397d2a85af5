"""Pure processing for asis: scans in, walls, orthoimages and detections out. Never imports viser."""
