//! The domain: the Segway's parameters, dynamics, open-loop analysis and the two-mode controller.
//! Nothing here knows about FMI.
