-- Drops one queued job. ARGV: prefix, session, object. Returns 1 if it was queued.
local P, s, o = ARGV[1], ARGV[2], ARGV[3]
if redis.call('ZREM', P .. 'q:' .. s, o) == 0 then return 0 end
redis.call('HDEL', P .. 'job', s .. ':' .. o)
redis.call('HDEL', P .. 'jobgen', s .. ':' .. o)
redis.call('HDEL', P .. 'attempts', s .. ':' .. o)
redis.call('HINCRBY', P .. 'stats', 'cancelled', 1)
return 1
