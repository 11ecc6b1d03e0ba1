//! The collected transitions as MCAP: writer and checked reader.
