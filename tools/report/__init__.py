"""Tables and figures of the dynamometer, the fiber fit, the energetics and runs from a walk (no physics decided here)."""
