"""Driver for JAKA Zu arms over the controller's TCP/IP protocol (ports 10001 and 10000)."""

from drivers.jaka.driver import JakaConfig, JakaDriver

__all__ = ["JakaConfig", "JakaDriver"]
