"""ROS 2 message handling without a ROS install: the CDR codec (:mod:`.cdr`) and the message
definitions motonav reads and writes (:mod:`.msgs`)."""
