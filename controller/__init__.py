"""The controller: executes library motions in MuJoCo (a later issue)."""
