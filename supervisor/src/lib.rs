//! The tipguard supervisor: the pure tick and the real-time process around it.
