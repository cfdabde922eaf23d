-- Re-ranks one queued job. ARGV: prefix, session, object, priority.
-- Returns 1 if it was queued.
local P, s, o = ARGV[1], ARGV[2], ARGV[3]
local q = P .. 'q:' .. s
if not redis.call('ZSCORE', q, o) then return 0 end
redis.call('ZADD', q, ARGV[4], o)
return 1
