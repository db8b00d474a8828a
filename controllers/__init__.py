"""Controllers behind one Protocol and one registry (see controllers.base)."""
