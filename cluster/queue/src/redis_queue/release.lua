-- A worker hands back a job it failed on (its render panicked, or its
-- payload is unreadable): the lease expires now, and the reaper (run next)
-- retries the job or, after too many attempts or when `final` is 1,
-- dead-letters it. ARGV: prefix, lease, final (0 or 1), why.
-- Returns 1, or 0 if the lease was no longer the worker's.
local P, lease = ARGV[1], ARGV[2]
if not redis.call('ZSCORE', P .. 'inflight', lease) then return 0 end
redis.call('ZADD', P .. 'inflight', 0, lease)
redis.call('HSET', P .. 'failed', lease, ARGV[3] .. ARGV[4])
return 1
