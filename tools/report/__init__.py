"""Tables and figures of the dynamometer, the fiber fit and runs from a walk (no physics decided here)."""
