//! Cartomatic fusion server: validation, association, evidence fusion, HTTP API and MCAP log.
//! Its modules arrive with the fusion-server issue (#6).
