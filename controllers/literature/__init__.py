"""The literature's controllers, shipped as plug-ins (entry points of the group `qcsim.controllers`)."""
