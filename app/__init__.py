"""The asis application: command line and the viser review server. All UI state lives here."""
