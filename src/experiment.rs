//! The paper's experiment protocol: every method run many times, best runs averaged (issue 3).
//! STATUS: skeleton; the experiment work fills it in.
